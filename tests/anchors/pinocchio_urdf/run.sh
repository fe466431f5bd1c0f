#!/usr/bin/env bash
# URDF import anchor: `model-gen import` of a URDF against Pinocchio's buildModelFromUrdf of
# the same file (crba, rnea at random states; compare.py). Outside CI.
#
#   tests/anchors/pinocchio_urdf/run.sh [URDF [STATES]]   (default: the UR5 written for the
#                                                          tests, model-gen/tests/fixtures/ur5.urdf)
#
# Uses (or creates) the venv of the Pinocchio arm anchor, target/anchors/pinocchio_arm/venv,
# with `pip install pin`; builds the model-gen CLI in release.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../../.." && pwd)"
URDF="${1:-$ROOT/model-gen/tests/fixtures/ur5.urdf}"
STATES="${2:-20}"
PYTHON="${PYTHON:-python3}"
VENV="$ROOT/target/anchors/pinocchio_arm/venv"
OUT="$ROOT/target/anchors/pinocchio_urdf"
mkdir -p "$OUT"
if [ ! -x "$VENV/bin/python" ]; then
    "$PYTHON" -m venv "$VENV"
fi
if ! "$VENV/bin/python" -c 'import pinocchio' 2>/dev/null; then
    "$VENV/bin/python" -m pip install --quiet pin
fi
echo "== cargo build --release -p model-gen --features cli"
(cd "$ROOT" && cargo build --quiet --release -p model-gen --features cli)
MODEL_GEN="$ROOT/target/release/model-gen"
SPEC="$OUT/$(basename "${URDF%.urdf}").toml"
echo "== model-gen import ${URDF#$ROOT/} -o ${SPEC#$ROOT/}"
"$MODEL_GEN" import "$URDF" -o "$SPEC"
"$MODEL_GEN" check "$SPEC"
"$VENV/bin/python" "$HERE/compare.py" "$URDF" "$SPEC" "$MODEL_GEN" "$STATES"
