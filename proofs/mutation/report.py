"""Summarise a mutmut 3 run (its ``mutants/**/*.meta`` files): killed / surviving mutants per
file, the survivors, and an exit status against a target kill rate:
``python -m proofs.mutation.report MUTANTS_DIR [TARGET]``. Timeouts count as killed; mutants
in code no selected test reaches ("no tests") count as surviving."""

from __future__ import annotations

import json
import re
import sys
from collections import Counter
from pathlib import Path

STATUS = {
    1: "killed",
    3: "killed",
    0: "survived",
    5: "no tests",
    33: "no tests",
    34: "skipped",
    36: "timeout",
    24: "timeout",
    -24: "timeout",
    152: "timeout",
    255: "timeout",
    None: "not checked",
}


# Explanation code (witness sentences, JSON export): outside what proofs/ checks; counted apart.
PRESENTATION = re.compile(r"Verdict.to_dict|Witness.reason|x__json_num")


def main(argv: list[str]) -> int:
    root = Path(argv[0])
    target = float(argv[1]) if len(argv) > 1 else 90.0
    per: dict[str, Counter[str]] = {}
    survivors: list[str] = []
    apart: Counter[str] = Counter()
    for meta in sorted(root.rglob("*.py.meta")):
        codes = json.loads(meta.read_text())["exit_code_by_key"]
        name = str(meta.relative_to(root))[: -len(".meta")]
        c = per.setdefault(name, Counter())
        for key, code in codes.items():
            status = STATUS.get(code, "suspicious")
            if PRESENTATION.search(key):
                apart[status] += 1
                continue
            c[status] += 1
            if status in ("survived", "no tests", "suspicious"):
                survivors.append(f"{key} ({status})")
    tk = ts = 0
    print(
        f"{'file':<24} {'killed':>7} {'timeout':>8} {'survived':>9} {'no tests':>9} {'unchecked':>10}  rate"
    )
    for name, c in per.items():
        k = c["killed"] + c["timeout"]
        s = c["survived"] + c["no tests"] + c["suspicious"]
        if k + s == 0 and not c["not checked"]:
            continue
        tk, ts = tk + k, ts + s
        rate = 100.0 * k / (k + s) if k + s else 100.0
        cols = (
            f"{c['killed']:>7} {c['timeout']:>8} {c['survived']:>9} {c['no tests']:>9} {c['not checked']:>10}"
        )
        print(f"{name:<24} {cols}  {rate:5.1f}%")
    total = 100.0 * tk / (tk + ts) if tk + ts else 0.0
    print(f"{'total':<24} killed {tk}, surviving {ts}: {total:5.1f}% killed (target {target:.0f}%)")
    if apart:
        print(f"not counted (explanation code: Verdict.to_dict, Witness.reason, _json_num): {dict(apart)}")
    print("\nsurviving mutants (see them with `mutmut show NAME` in the scratch copy):")
    for s in survivors:
        print(f"  {s}")
    return 0 if total >= target else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
