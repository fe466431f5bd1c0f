#!/usr/bin/env bash
# knee_5bar inverse dynamics: generated Rust beside SymPy's cse C, in one run (see README.md).
#
#   tests/anchors/sympy_knee5bar/run.sh [rounds [reps [states]]]     (defaults 25 4 1000)
#
# Steps: pip install sympy if missing; derive.py (spec -> sympy_knee.c/.h); write and build the
# ffi staticlib (cargo build --release --offline, own [workspace], the workspace's Cargo.lock
# copied in, RUSTFLAGS=-C target-cpu=native, target dir target/anchors); gcc -O3 -march=native
# the harness with sympy_knee.c and the staticlib; run it; print the summary.
# Environment: PYTHON (python3), CC (gcc), ALLOW_ONLINE=1 retries the cargo build online if
# the offline build fails (it is reported either way).
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../../.." && pwd)"
PYTHON="${PYTHON:-python3}"
CC="${CC:-gcc}"
TARGET_DIR="$ROOT/target/anchors"
OUT="$TARGET_DIR/sympy_knee5bar"
ROUNDS="${1:-25}"
REPS="${2:-4}"
STATES="${3:-1000}"
mkdir -p "$OUT"

# 1. SymPy.
if ! "$PYTHON" -c 'import sympy' 2>/dev/null; then
    echo "== pip install sympy"
    "$PYTHON" -m pip install --quiet sympy
fi

# 2. Derive the C.
echo "== derive (SymPy LagrangesMethod -> cse -> ccode)"
"$PYTHON" "$HERE/derive.py" --out "$HERE" | tee "$OUT/derive.log"
SYMPY_OPS_LINE="$(grep '^sympy ops:' "$OUT/derive.log" | sed 's/^sympy ops: //')"
SYMPY_VERSION="$("$PYTHON" -c 'import sympy; print(sympy.__version__)')"

# 3. The ffi staticlib over generated::knee_5bar.
FFI="$HERE/ffi"
mkdir -p "$FFI/src"
write_if_changed() { # path, content on stdin: keeps mtimes (and cargo's cache) when unchanged
    local tmp
    tmp="$(mktemp)"
    cat >"$tmp"
    if [ -f "$1" ] && cmp -s "$tmp" "$1"; then rm -f "$tmp"; else mv "$tmp" "$1"; fi
}
write_if_changed "$FFI/Cargo.toml" <<'EOF'
# Written by ../run.sh. A C ABI over generated::knee_5bar for the SymPy anchor benchmark;
# its own workspace, outside the main one and outside CI.
[package]
name = "knee5bar-ffi"
version = "0.0.0"
edition = "2024"
publish = false

[lib]
crate-type = ["staticlib"]
path = "src/lib.rs"

[dependencies]
generated = { path = "../../../../generated" }
libm = "0.2"

[profile.release]
opt-level = 3
codegen-units = 1
lto = true

[workspace]
EOF
write_if_changed "$FFI/src/lib.rs" <<'EOF'
//! Written by ../run.sh: the C ABI the harness calls, over `generated::knee_5bar` with the
//! default parameters. 0 on success, 1 on a `ModelError` (outputs then NaN).
use generated::knee_5bar::{self as k, Params};

/// τ = inverse_dynamics(q, q̇_a, q̈_a): `q` has N = 4 entries (model order), the rest NA = 2.
///
/// # Safety
/// The pointers must be valid for 4, 2, 2 and 2 `f64`s.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ours_inverse_dynamics(
    q: *const f64,
    qd_a: *const f64,
    qdd_a: *const f64,
    tau: *mut f64,
) -> i32 {
    let (q, qd_a, qdd_a) = unsafe {
        (
            &*(q as *const [f64; k::N]),
            &*(qd_a as *const [f64; k::NA]),
            &*(qdd_a as *const [f64; k::NA]),
        )
    };
    let tau = unsafe { &mut *(tau as *mut [f64; k::NA]) };
    match k::inverse_dynamics(&Params::default(), q, qd_a, qdd_a) {
        Ok(t) => {
            *tau = t;
            0
        }
        Err(_) => {
            *tau = [f64::NAN; k::NA];
            1
        }
    }
}

/// τ = inverse_dynamics_at(Kinematics { q, sin, cos }, q̇_a, q̈_a): the sines and cosines of
/// q are handed in (as a controller computing them once per cycle would); `q`, `sin` and `cos`
/// have N = 4 entries (model order), the rest NA = 2.
///
/// # Safety
/// The pointers must be valid for 4, 4, 4, 2, 2 and 2 `f64`s.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ours_inverse_dynamics_at(
    q: *const f64,
    sin: *const f64,
    cos: *const f64,
    qd_a: *const f64,
    qdd_a: *const f64,
    tau: *mut f64,
) -> i32 {
    let kin = unsafe {
        k::Kinematics {
            q: *(q as *const [f64; k::N]),
            sin: *(sin as *const [f64; k::N]),
            cos: *(cos as *const [f64; k::N]),
        }
    };
    let (qd_a, qdd_a) = unsafe {
        (&*(qd_a as *const [f64; k::NA]), &*(qdd_a as *const [f64; k::NA]))
    };
    let tau = unsafe { &mut *(tau as *mut [f64; k::NA]) };
    match k::inverse_dynamics_at(&Params::default(), &kin, qd_a, qdd_a) {
        Ok(t) => {
            *tau = t;
            0
        }
        Err(_) => {
            *tau = [f64::NAN; k::NA];
            1
        }
    }
}

/// Kinematics::new(q), its sines and cosines written to `sin` and `cos` (NaN on an error).
///
/// # Safety
/// The pointers must be valid for 4 `f64`s each.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ours_kinematics_new(q: *const f64, sin: *mut f64, cos: *mut f64) -> i32 {
    let q = unsafe { &*(q as *const [f64; k::N]) };
    let (sin, cos) = unsafe {
        (&mut *(sin as *mut [f64; k::N]), &mut *(cos as *mut [f64; k::N]))
    };
    match k::Kinematics::new(q) {
        Ok(kin) => {
            *sin = kin.sin;
            *cos = kin.cos;
            0
        }
        Err(_) => {
            *sin = [f64::NAN; k::N];
            *cos = [f64::NAN; k::N];
            1
        }
    }
}

/// The trig floor of the generated side: libm sin and cos of q1..q4, summed.
///
/// # Safety
/// `q` must be valid for 4 `f64`s.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ours_trig_floor(q: *const f64) -> f64 {
    let q = unsafe { &*(q as *const [f64; k::N]) };
    q.iter().map(|&x| libm::sin(x) + libm::cos(x)).sum()
}

/// q = passive_coordinates(q_a) in the spec's default assembly mode (the guess, only checked
/// to be finite, is the middle of each joint's limits).
///
/// # Safety
/// `qa` must be valid for 2 `f64`s, `q` for 4.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ours_passive_coordinates(qa: *const f64, q: *mut f64) -> i32 {
    let qa = unsafe { &*(qa as *const [f64; k::NA]) };
    let q = unsafe { &mut *(q as *mut [f64; k::N]) };
    let guess: [f64; k::N] = core::array::from_fn(|i| {
        let (lo, hi) = k::JOINT_LIMITS[i];
        if lo.is_finite() && hi.is_finite() { 0.5 * (lo + hi) } else { 0.0 }
    });
    match k::passive_coordinates(&Params::default(), qa, &guess) {
        Ok(v) => {
            *q = v;
            0
        }
        Err(_) => {
            *q = [f64::NAN; k::N];
            1
        }
    }
}
EOF
cp "$ROOT/Cargo.lock" "$FFI/Cargo.lock"
echo "== cargo build --release --offline (ffi staticlib, target dir ${TARGET_DIR#$ROOT/})"
OFFLINE=ok
build_ffi() {
    RUSTFLAGS="-C target-cpu=native" CARGO_TARGET_DIR="$TARGET_DIR" \
        cargo build --release --manifest-path "$FFI/Cargo.toml" "$@"
}
if ! build_ffi --offline; then
    OFFLINE=failed
    echo "!! the offline cargo build failed" >&2
    if [ "${ALLOW_ONLINE:-0}" = 1 ]; then
        build_ffi
    else
        echo "!! rerun with ALLOW_ONLINE=1 to let cargo fetch" >&2
        exit 1
    fi
fi
LIB="$TARGET_DIR/release/libknee5bar_ffi.a"
test -f "$LIB"

# 4. The harness.
echo "== $CC -O3 -march=native harness.c sympy_knee.c -lknee5bar_ffi"
"$CC" -O3 -march=native -I"$HERE" "$HERE/harness.c" "$HERE/sympy_knee.c" \
    -L"$TARGET_DIR/release" -lknee5bar_ffi -lm -lpthread -ldl -o "$OUT/harness"

# 5. Run.
echo "== run"
"$OUT/harness" "$ROUNDS" "$REPS" "$STATES" | tee "$OUT/harness.log"
RESULT="$(grep '^RESULT ' "$OUT/harness.log")"
val() { sed -n "s/.* $1=\([^ ]*\).*/\1/p" <<<"$RESULT"; }

# The generated side's op count: a `Cost:` line on inverse_dynamics in the code that was built
# (the build's OUT_DIR copy), else in the golden file; n/a if there is none.
GEN_RS="$(ls -t "$TARGET_DIR"/release/build/generated-*/out/knee_5bar.rs 2>/dev/null | head -1 || true)"
GOLDEN="$ROOT/generated/golden/knee_5bar.rs"
if [ -z "$GEN_RS" ]; then
    GEN_RS="$GOLDEN"
    GEN_NOTE="golden file (no build copy found)"
elif cmp -s "$GEN_RS" "$GOLDEN"; then
    GEN_NOTE="built from the working tree; identical to generated/golden/knee_5bar.rs"
else
    GEN_NOTE="built from the working tree; DIFFERS from generated/golden/knee_5bar.rs (golden stale or emitter mid-change)"
fi
GEN_OPS="$("$PYTHON" - "$GEN_RS" <<'EOF'
import re, sys
text = open(sys.argv[1], encoding="utf-8").read().splitlines()
costs = {}
doc = []
for line in text:
    s = line.strip()
    if s.startswith("///"):
        doc.append(s)
        continue
    m = re.match(r"pub fn (\w+)", s)
    if m:
        for d in doc:
            c = re.search(r"Cost: (.*?)\.?$", d)
            if c:
                costs[m.group(1)] = c.group(1)
    doc = []
def total(c):
    return sum(int(n) for n in re.findall(r"(\d+) \w+", c))
if "inverse_dynamics" in costs:
    c = costs["inverse_dynamics"]
    print(f"{total(c)} ({c})")
else:
    parts = ["mass_matrix", "coriolis_matrix", "gravity_vector", "closure_jacobian", "closure_bias"]
    have = [p for p in parts if p in costs]
    s = sum(total(costs[p]) for p in have)
    print(f"n/a (no Cost line on inverse_dynamics; its emitted parts {'+'.join(have)} "
          f"count {s}, the model_kernel projection is uncounted)")
EOF
)"

echo
echo "knee_5bar inverse dynamics, $(val states) states, $(val rounds) rounds x $(val reps) sweeps"
printf 'generated: %s / %s ns (min / median)   sympy cse C: %s / %s ns   ratio %s / %s\n' \
    "$(val ours_min)" "$(val ours_med)" "$(val sympy_min)" "$(val sympy_med)" \
    "$(val ratio_min)" "$(val ratio_med)"
printf 'trig alone (min): glibc 4 sincos %s ns, libm 4 sin + 4 cos %s ns   per-round paired ratio (median) %s   0.5x target: %s ns\n' \
    "$(val trig_glibc_min)" "$(val trig_libm_min)" "$(val ratio_paired_med)" \
    "$("$PYTHON" -c "print(f'{0.5 * $(val sympy_min):.1f}')")"
printf 'given the cycle'"'"'s sin/cos (Kinematics): inverse_dynamics_at %s / %s ns (min / median)   ratio to sympy cse C (full function) %s / %s   per-round paired ratio (median) %s\n' \
    "$(val at_min)" "$(val at_med)" "$(val ratio_at_min)" "$(val ratio_at_med)" "$(val ratio_at_paired_med)"
printf 'Kinematics::new alone (kernel sincos of 4 angles + finite check): %s / %s ns per call (min / median)\n' \
    "$(val kin_new_min)" "$(val kin_new_med)"
echo "sympy ops: $SYMPY_OPS_LINE   generated ops: $GEN_OPS"
REV="$(git -C "$ROOT" rev-parse --short HEAD 2>/dev/null || echo '?')"
git -C "$ROOT" diff --quiet HEAD -- generated model-gen 2>/dev/null || REV="$REV + uncommitted generated/ or model-gen/ changes"
echo "generated code timed: $GEN_NOTE; tree $REV"
echo "agreement: max rel |dtau| $(val agree)   sympy $SYMPY_VERSION, $("$CC" --version | head -1), cargo offline: $OFFLINE"
echo "inverse_dynamics_at vs inverse_dynamics (sin/cos from Kinematics::new): bit-identical at $(val at_bitexact) of $(val states) states, max rel |dtau| $(val at_agree); fed glibc sincos instead: max rel $(val at_agree_glibc)"
echo "machine: $(lscpu 2>/dev/null | sed -n 's/^Model name: *//p' | head -1), $(nproc) cores, $(date -u +%Y-%m-%d)"
