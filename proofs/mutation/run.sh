#!/usr/bin/env bash
# make mutation: mutmut over the trusted base (shield/ less shield/testing/: the field rules and
# validators, the scalar verifier,
# dynamics, closed forms, the tracker and the batch twin) against the proofs' grid, drift,
# batch, tracker and regression tests and the mutation-sized emergency search oracle.
# Runs in a scratch copy (mutmut needs a [mutmut] config, which lives there, not in the
# repo), prints killed / surviving mutants per file and the survivors, writes the report to
# $REPORT (default: runs/mutation-report.txt, git-ignored) and exits non-zero when fewer than
# $TARGET percent (default 93) of the mutants are killed.
#   MUTATE="shield/kinematics.py shield/dynamics.py"   files to mutate (default: the trusted base)
#   SAMPLE="*__mutmut_*[37]"                            fnmatch patterns of mutant names: a bounded
#                                                       deterministic sample (default: every mutant)
#   PROOFS_EXAMPLES=20                                  hypothesis examples per test per mutant
#   JOBS=2                                              parallel mutant runs
#   TESTS="tests/test_proofs_verdicts.py ..."           the test files (default: the fourteen below)
#   KEEP=1                                              keep the scratch copy (mutmut show NAME there)
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
PY=${PY:-$ROOT/.venv/bin/python}
BIN=$(dirname "$PY")
MUTATE=${MUTATE:-shield/types.py shield/kinematics.py shield/dynamics.py shield/verifier.py shield/tracker.py shield/batch/types.py shield/batch/dynamics.py shield/batch/kinematics.py shield/batch/verifier.py}
SAMPLE=${SAMPLE:-}
TARGET=${TARGET:-93}
REPORT=${REPORT:-$ROOT/runs/mutation-report.txt}
JOBS=${JOBS:-2}
test -x "$BIN/mutmut" || "$PY" -m pip install --quiet "mutmut==3.8.1"
WORK=$(mktemp -d /tmp/shield-mutation.XXXXXX)
trap 'test -n "${KEEP:-}" || rm -rf "$WORK"' EXIT
# examples/ too: tests/test_batch.py's simulator scenes import it, and without a copy here the
# venv's editable install would hand them another checkout's examples (a main that is ahead of
# this tree's shield failed the stats run on 21 Dec 2026)
cp -r "$ROOT/shield" "$ROOT/proofs" "$ROOT/examples" "$WORK/"
mkdir "$WORK/tests"
TESTS=${TESTS:-tests/test_proofs_grid.py tests/test_proofs_verdicts.py tests/test_proofs_drift.py tests/test_proofs_bugs.py tests/test_fail_closed.py tests/test_verifier_unit.py tests/test_batch.py tests/test_tracker_unit.py tests/test_tracker_props.py tests/test_tracker_broken.py tests/test_emergency_mutation.py tests/test_types_json.py tests/test_bad_input.py tests/test_front_shortcuts.py}
for t in $TESTS; do cp "$ROOT/$t" "$WORK/tests/"; done
# the tests' shared helpers (oracles, worlds, broken variants) and data (the emergency search's
# worst scenes, the regression files): everything in tests/ but the test files and conftest.py
for h in "$ROOT"/tests/*; do case $(basename "$h") in test_*|conftest.py|__pycache__) ;; *) cp -r "$h" "$WORK/tests/";; esac; done
# Derandomized Hypothesis: the same examples for every mutant, so runs are reproducible.
cat > "$WORK/tests/conftest.py" <<'PY'
from hypothesis import settings

settings.register_profile("mutation", derandomize=True, database=None, deadline=None)
settings.load_profile("mutation")
PY
cd "$WORK"
{
  echo "[mutmut]"
  echo "source_paths = shield"
  echo "only_mutate ="
  for m in $MUTATE; do echo "    $m"; done
  echo "also_copy ="
  echo "    proofs"
  echo "    examples"
  echo "pytest_add_cli_args_test_selection ="
  for t in $TESTS; do echo "    $t"; done
  echo "pytest_add_cli_args = -p no:cacheprovider -x -q"
} > setup.cfg
export PROOFS_EXAMPLES=${PROOFS_EXAMPLES:-20}
export HYPOTHESIS_PROFILE=${HYPOTHESIS_PROFILE:-quick}  # tests/oracles.py: a quarter of the examples
# shellcheck disable=SC2086  # SAMPLE is a list of patterns, quoted against the shell's globbing
set -f
"$BIN/mutmut" run --max-children "$JOBS" $SAMPLE > mutmut.log 2>&1 || true
set +f
mkdir -p "$(dirname "$REPORT")"
"$PY" -m proofs.mutation.report mutants "$TARGET" | tee "$REPORT"
