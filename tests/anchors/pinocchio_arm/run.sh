#!/usr/bin/env bash
# Pinocchio anchor: the generated 6R (UR5), 3R (spatial_arm) and planar 7R (serial_chain_7)
# against Pinocchio's rnea, crba and aba, in one C++ process (see README.md). Outside CI.
#
#   tests/anchors/pinocchio_arm/run.sh [rounds [reps [states]]]     (defaults 25 2 1000)
#
# Steps: a venv under target/anchors/pinocchio_arm/ with `pip install pin cmeel-eigen`;
# urdf.py (spec -> URDF, same frames); the ffi crate (staticlib + cdylib over `generated`,
# own [workspace], the workspace's Cargo.lock copied in, cargo build --release --offline,
# RUSTFLAGS=-C target-cpu=native, target dir target/anchors); check.py (Pinocchio's Python
# bindings vs the generated code through the cdylib, and the parsed model saved as text);
# g++ -O3 -march=native -DNDEBUG harness.cpp against the wheel's headers (Pinocchio header-only)
# and libboost_serialization, linked with the staticlib; run it per arm; print the summary.
# Environment: ARMS (default "ur5 spatial_arm serial_chain_7"), PYTHON (python3, for the
# venv), CXX (g++), PIN_WHEEL=1 (time the wheel's precompiled Pinocchio instead of header-only),
# ALLOW_ONLINE=1 retries the cargo build online if the offline one fails.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../../.." && pwd)"
PYTHON="${PYTHON:-python3}"
CXX="${CXX:-g++}"
ARMS="${ARMS:-ur5 spatial_arm serial_chain_7}"
TARGET_DIR="$ROOT/target/anchors"
OUT="$TARGET_DIR/pinocchio_arm"
VENV="$OUT/venv"
ROUNDS="${1:-25}"
REPS="${2:-2}"
STATES="${3:-1000}"
mkdir -p "$OUT"

# 1. Pinocchio (the `pin` wheel) and Eigen's headers (`cmeel-eigen`) in a venv.
if [ ! -x "$VENV/bin/python" ]; then
    echo "== $PYTHON -m venv ${VENV#$ROOT/}"
    "$PYTHON" -m venv "$VENV"
fi
PY="$VENV/bin/python"
if ! "$PY" -c 'import pinocchio' 2>/dev/null \
    || [ ! -f "$("$PY" -c 'import cmeel, sys; print(cmeel.__path__[0])' 2>/dev/null)/../cmeel.prefix/include/eigen3/Eigen/Core" ]; then
    echo "== pip install pin cmeel-eigen"
    "$VENV/bin/pip" install --quiet pin cmeel-eigen
fi
PREFIX="$("$PY" -c 'import cmeel, os; print(os.path.realpath(os.path.join(cmeel.__path__[0], "..", "cmeel.prefix")))')"
test -f "$PREFIX/include/pinocchio/algorithm/rnea.hpp" || { echo "!! no Pinocchio headers under $PREFIX/include" >&2; exit 1; }
test -f "$PREFIX/include/eigen3/Eigen/Core" || { echo "!! no Eigen headers under $PREFIX/include/eigen3" >&2; exit 1; }
PIN_VERSION="$("$PY" -c 'import pinocchio; print(pinocchio.__version__)')"
EIGEN_VERSION="$("$VENV/bin/pip" show cmeel-eigen 2>/dev/null | sed -n 's/^Version: //p')"
echo "== pinocchio $PIN_VERSION, eigen $EIGEN_VERSION (cmeel prefix ${PREFIX#$ROOT/})"

# 2. The URDFs, from the specs.
declare -A GRAVITY LIMITS
for arm in $ARMS; do
    info="$("$PY" "$HERE/urdf.py" "$ROOT/model-spec/specs/$arm.toml" "$OUT/$arm.urdf")"
    GRAVITY[$arm]="$(sed -n 's/^gravity //p' <<<"$info")"
    LIMITS[$arm]="$(sed -n 's/^limits //p' <<<"$info")"
done

# 3. The ffi crate over `generated`.
FFI="$HERE/ffi"
cp "$ROOT/Cargo.lock" "$FFI/Cargo.lock"
echo "== cargo build --release --offline (ffi staticlib + cdylib, target dir ${TARGET_DIR#$ROOT/})"
OFFLINE=ok
build_ffi() {
    RUSTFLAGS="-C target-cpu=native" CARGO_TARGET_DIR="$TARGET_DIR" \
        cargo build --release --manifest-path "$FFI/Cargo.toml" "$@"
}
if ! build_ffi --offline; then
    OFFLINE=failed
    echo "!! the offline cargo build failed" >&2
    if [ "${ALLOW_ONLINE:-0}" = 1 ]; then build_ffi; else
        echo "!! rerun with ALLOW_ONLINE=1 to let cargo fetch" >&2
        exit 1
    fi
fi
LIB_A="$TARGET_DIR/release/libpinocchio_arm_ffi.a"
LIB_SO="$TARGET_DIR/release/libpinocchio_arm_ffi.so"
test -f "$LIB_A" && test -f "$LIB_SO"

# 4. Pinocchio's Python bindings vs the generated code; the parsed models saved for the harness.
for arm in $ARMS; do
    # shellcheck disable=SC2086
    "$PY" "$HERE/check.py" "$LIB_SO" "$arm" "$OUT/$arm.urdf" ${GRAVITY[$arm]} ${LIMITS[$arm]} \
        --save "$OUT/$arm.model.txt" | tee "$OUT/$arm.check.log"
done

# 5. The harness (the object is rebuilt only when harness.cpp or the flags change: compiling
# Pinocchio's serialization headers takes minutes).
# PIN_WHEEL=1 times the wheel's own precompiled rnea/crba/aba instead
# (PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION, libpinocchio_default; then without -march=native,
# so that Eigen's alignment matches the library's build).
if [ "${PIN_WHEEL:-0}" = 1 ]; then
    PIN_MODE="the wheel's precompiled instantiations (libpinocchio_default), harness -O3 without -march=native"
    CXXFLAGS=(-std=c++17 -O3 -DNDEBUG -DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION)
    PIN_LIBS=(-lpinocchio_default)
else
    PIN_MODE="header-only, instantiated in the harness with -O3 -march=native -DNDEBUG"
    CXXFLAGS=(-std=c++17 -O3 -march=native -DNDEBUG)
    PIN_LIBS=()
fi
SHOWN_FLAGS="${CXXFLAGS[*]}"
CXXFLAGS+=(-DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30
    -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS -DBOOST_FUSION_INVOKE_MAX_ARITY=12
    -Wno-deprecated-declarations -isystem "$PREFIX/include" -isystem "$PREFIX/include/eigen3")
STAMP="$(printf '%s\n' "$CXX" "${CXXFLAGS[@]}" "$PIN_VERSION" | cat - "$HERE/harness.cpp" | sha256sum | cut -c1-16)"
OBJ="$OUT/harness-$STAMP.o"
if [ ! -f "$OBJ" ]; then
    echo "== $CXX $SHOWN_FLAGS -c harness.cpp (a few minutes)"
    "$CXX" "${CXXFLAGS[@]}" -c "$HERE/harness.cpp" -o "$OBJ.tmp"
    mv "$OBJ.tmp" "$OBJ"
fi
echo "== link harness with ${LIB_A#$ROOT/} and libboost_serialization"
"$CXX" "$OBJ" "$LIB_A" -L"$PREFIX/lib" -Wl,-rpath,"$PREFIX/lib" "${PIN_LIBS[@]}" \
    -lboost_serialization -lm -lpthread -ldl -o "$OUT/harness"

# 6. Run, one process per arm.
for arm in $ARMS; do
    echo "== harness $arm ($STATES states, $ROUNDS rounds x $REPS sweeps)"
    # shellcheck disable=SC2086
    "$OUT/harness" "$arm" "$OUT/$arm.model.txt" ${GRAVITY[$arm]} "$STATES" "$ROUNDS" "$REPS" \
        ${LIMITS[$arm]} | tee "$OUT/$arm.harness.log"
done

# Summary, and where the timed code came from.
echo
echo "generated / pinocchio, ns per call (min over rounds; median in brackets); ratio of the mins, of the medians, median of the per-round ratios"
for arm in $ARMS; do
    grep '^RESULT ' "$OUT/$arm.harness.log" | while read -r line; do
        val() { sed -n "s/.* $1=\([^ ]*\).*/\1/p" <<<"$line"; }
        printf '%-15s %-22s generated %8s [%8s]   %-14s %8s [%8s]   ratio %s / %s / %s\n' \
            "$arm" "$(val what)" "$(val gen_min)" "$(val gen_med)" "$(val pin)" "$(val pin_min)" \
            "$(val pin_med)" "$(val ratio_min)" "$(val ratio_med)" "$(val ratio_paired)"
    done
done
for arm in $ARMS; do
    GEN_RS="$(ls -t "$TARGET_DIR"/release/build/generated-*/out/"$arm".rs 2>/dev/null | head -1 || true)"
    GOLDEN="$ROOT/generated/golden/$arm.rs"
    if [ -z "$GEN_RS" ]; then note="no build copy found";
    elif cmp -s "$GEN_RS" "$GOLDEN"; then note="identical to generated/golden/$arm.rs";
    else note="DIFFERS from generated/golden/$arm.rs (golden stale or emitter mid-change)"; fi
    # The `Cost:` line of the doc comment above `pub fn inverse_dynamics(`.
    cost="$(awk '/^\/\/\/ Cost:/{c=$0} /^pub fn /{if ($0 ~ /^pub fn inverse_dynamics\(/) {print c; exit}; c=""}' \
        "${GEN_RS:-$GOLDEN}" 2>/dev/null | sed 's|/// Cost: ||')"
    echo "$arm: generated code timed: $note; inverse_dynamics ${cost:-cost n/a}"
done
REV="$(git -C "$ROOT" rev-parse --short HEAD 2>/dev/null || echo '?')"
git -C "$ROOT" diff --quiet HEAD -- generated model-gen model-spec/specs 2>/dev/null || REV="$REV + uncommitted generated/, model-gen/ or spec changes"
echo "pinocchio: $PIN_MODE"
echo "tree $REV; pinocchio $PIN_VERSION (pip wheel \`pin\`), eigen $EIGEN_VERSION, $("$CXX" --version | head -1), cargo offline: $OFFLINE"
echo "machine: $(lscpu 2>/dev/null | sed -n 's/^Model name: *//p' | head -1), $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%Y-%m-%d)"
