#!/usr/bin/env bash
# The session store's tests against PostgreSQL: installs the server from Debian's packages if it
# is missing (apt-get; needs root), starts a private, throw-away cluster (its own directory,
# port and socket, listening on 127.0.0.1 only; the system's cluster, if any, is not touched),
# runs `runtime/tests/store_sessions.rs` and `store_html_browser.rs` with `--features postgres`
# against it (KNEE_REHAB_TEST_PG), then stops it and removes it, whatever the tests did.
#
#   runtime/scripts/postgres-tests.sh            # from anywhere; PGTEST_PORT=… to pick the port
set -euo pipefail
cd "$(dirname "$0")/../.."

find_bin() { ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1; }
PGBIN=$(find_bin)
if [ -z "$PGBIN" ] || [ ! -x "$PGBIN/initdb" ]; then
    echo "postgres-tests: no PostgreSQL server here: installing Debian's postgresql package"
    if [ "$(id -u)" -ne 0 ]; then
        echo "postgres-tests: installing needs root (apt-get install postgresql)" >&2
        exit 2
    fi
    apt-get update -q
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q postgresql
    PGBIN=$(find_bin)
fi
echo "postgres-tests: server $("$PGBIN/postgres" --version)"

# The server refuses to run as root: as root, run it as the package's `postgres` user.
if [ "$(id -u)" -eq 0 ]; then
    as_server() { runuser -u postgres -- "$@"; }
else
    as_server() { "$@"; }
fi

DIR=$(mktemp -d /tmp/knee-rehab-pg.XXXXXX)
chmod 700 "$DIR"
if [ "$(id -u)" -eq 0 ]; then chown postgres "$DIR"; fi
PORT=${PGTEST_PORT:-$((20000 + RANDOM % 20000))}
stop() {
    as_server "$PGBIN/pg_ctl" -D "$DIR/data" -m fast -w stop >/dev/null 2>&1 || true
    echo "postgres-tests: server stopped"
    rm -rf "$DIR"
}
trap stop EXIT

# Trust on a loopback-only, throw-away cluster: nothing else can reach it, and it is gone after.
as_server "$PGBIN/initdb" -D "$DIR/data" -U knee -A trust --no-sync -E UTF8 >/dev/null
as_server "$PGBIN/pg_ctl" -D "$DIR/data" -l "$DIR/server.log" -w \
    -o "-p $PORT -k $DIR -c listen_addresses=127.0.0.1 -c fsync=off" start >/dev/null
echo "postgres-tests: server started on 127.0.0.1:$PORT (data in $DIR)"
as_server "$PGBIN/createdb" -h 127.0.0.1 -p "$PORT" -U knee knee_rehab_test

export KNEE_REHAB_TEST_PG="postgres://knee@127.0.0.1:$PORT/knee_rehab_test"
status=0
cargo test -p runtime --release --features postgres \
    --test store_sessions --test store_html_browser -- --nocapture || status=$?
echo "postgres-tests: sessions in the server's store after the tests:"
psql "$KNEE_REHAB_TEST_PG" -At -c \
    "SELECT status, COUNT(*) FROM sessions GROUP BY status ORDER BY status" || true
exit $status
