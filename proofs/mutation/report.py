"""Summarise a cosmic-ray session: killed / surviving mutants per file, the survivors, and an
exit status against a target kill rate: ``python -m proofs.mutation.report SESSION [TARGET]``."""

from __future__ import annotations

import sqlite3
import sys
from collections import Counter


def main(argv: list[str]) -> int:
    path = argv[0]
    target = float(argv[1]) if len(argv) > 1 else 90.0
    db = sqlite3.connect(path)
    rows = db.execute(
        "select s.module_path, s.operator_name, s.start_pos_row, s.start_pos_col, r.worker_outcome, "
        "r.test_outcome from mutation_specs s left join work_results r on s.job_id = r.job_id"
    ).fetchall()
    per: dict[str, Counter[str]] = {}
    survivors = []
    for mod, op, row, col, worker, test in rows:
        c = per.setdefault(mod, Counter())
        if worker is None:
            c["pending"] += 1
        elif worker.lower() == "skipped":
            c["filtered"] += 1
        elif worker.lower() != "normal" or (test or "").lower() == "incompetent":
            c["incompetent"] += 1
        elif (test or "").lower() == "killed":
            c["killed"] += 1
        else:
            c["survived"] += 1
            survivors.append((mod, row, col, op))
    tk = ts = 0
    print(
        f"{'file':<24} {'killed':>7} {'survived':>9} {'incompetent':>12} {'filtered':>9} {'pending':>8}  rate"
    )
    for mod, c in sorted(per.items()):
        k, s = c["killed"], c["survived"]
        tk, ts = tk + k, ts + s
        rate = 100.0 * k / (k + s) if k + s else 100.0
        cols = f"{k:>7} {s:>9} {c['incompetent']:>12} {c['filtered']:>9} {c['pending']:>8}"
        print(f"{mod:<24} {cols}  {rate:5.1f}%")
    total = 100.0 * tk / (tk + ts) if tk + ts else 100.0
    print(f"{'total':<24} {tk:>7} {ts:>9}{'':>32}  {total:5.1f}% (target {target:.0f}%)")
    print("\nsurviving mutants (file:line:col operator):")
    for mod, row, col, op in sorted(survivors):
        print(f"  {mod}:{row}:{col} {op.split('/')[-1]}")
    return 0 if total >= target else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
