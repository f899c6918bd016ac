#!/usr/bin/env bash
# Mutation testing of shield/ against the proofs' drift and property tests (cosmic-ray).
# Runs in a scratch copy (cosmic-ray edits the files it mutates), prints killed/surviving
# mutants, writes the report to $REPORT (default: mutation-report.txt in the repo root) and
# exits non-zero when fewer than $TARGET percent (default 90) are killed.
#   MUTATE="shield/kinematics.py shield/dynamics.py"   files to mutate (default: the three)
#   PROOFS_EXAMPLES=20                                  hypothesis examples per test per mutant
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
PY=${PY:-$ROOT/.venv/bin/python}
BIN=$(dirname "$PY")
MUTATE=${MUTATE:-shield/kinematics.py shield/dynamics.py shield/verifier.py}
TARGET=${TARGET:-90}
REPORT=${REPORT:-$ROOT/mutation-report.txt}
WORK=$(mktemp -d /tmp/shield-mutation.XXXXXX)
trap 'rm -rf "$WORK"' EXIT
cp -r "$ROOT/shield" "$ROOT/proofs" "$WORK/"
mkdir "$WORK/tests"
cp "$ROOT"/tests/test_proofs_grid.py "$ROOT"/tests/test_proofs_drift.py "$ROOT"/tests/test_proofs_bugs.py "$WORK/tests/"
cd "$WORK"
paths=$(printf '"%s", ' $MUTATE)
cat > cr.toml <<TOML
[cosmic-ray]
module-path = [${paths%, }]
timeout = 60.0
excluded-modules = []
test-command = "env PROOFS_EXAMPLES=${PROOFS_EXAMPLES:-20} $PY -m pytest -x -q -p no:cacheprovider -p no:randomly tests/test_proofs_grid.py tests/test_proofs_drift.py tests/test_proofs_bugs.py"

[cosmic-ray.distributor]
name = "local"

[cosmic-ray.filters.operators-filter]
# arithmetic and comparison swaps that floats reject at once (bitwise, shifts, //, %, **,
# identity comparisons) are left out: they only measure that Python raises TypeError
exclude-operators = [
  "core/ReplaceBinaryOperator_.*_(FloorDiv|Mod|Pow|RShift|LShift|BitOr|BitAnd|BitXor)",
  "core/ReplaceBinaryOperator_(FloorDiv|Mod|Pow|RShift|LShift|BitOr|BitAnd|BitXor)_.*",
  "core/ReplaceComparisonOperator_.*_(Is|IsNot)",
  "core/ReplaceComparisonOperator_(Is|IsNot)_.*",
]
TOML
"$PY" -c "import shield, sys; assert shield.__file__.startswith('$WORK'), shield.__file__"
"$BIN/cosmic-ray" init cr.toml session.sqlite
"$BIN/cr-filter-operators" session.sqlite cr.toml
"$BIN/cosmic-ray" exec cr.toml session.sqlite
"$PY" -m proofs.mutation.report session.sqlite "$TARGET" | tee "$REPORT"
