"""``python -m proofs``: discharge every obligation, print the table, exit non-zero unless all
are proved (unknown, timeout, vacuous and refuted are failures).

Options: ``-k SUBSTR`` runs only obligations whose name contains SUBSTR; ``--variants``
also runs every deliberately wrong variant (each must be refuted); ``-j N`` worker
processes (default 2).
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor

from . import load_all
from .core import REGISTRY, Outcome


def _run_one(job: tuple[str, str | None]) -> tuple[str, str | None, Outcome, float]:
    load_all()
    name, variant = job
    t0 = time.perf_counter()
    try:
        out = REGISTRY[name].check(variant)
    except Exception as exc:  # a crash is a failure, not a proof
        out = Outcome("error", f"{type(exc).__name__}: {exc}")
    if not isinstance(out, Outcome):
        out = Outcome("error", f"obligation returned {type(out).__name__}, not an Outcome")
    cex = None if out.counterexample is None else {k: str(v) for k, v in out.counterexample.items()}
    out = Outcome(out.status, out.detail, cex)
    return name, variant, out, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m proofs")
    p.add_argument("-k", default="", help="only obligations whose name contains this")
    p.add_argument("--variants", action="store_true", help="also refute the wrong variants")
    p.add_argument("-j", type=int, default=2, help="worker processes")
    p.add_argument("--markdown", action="store_true", help="print the obligations as markdown")
    args = p.parse_args(argv)
    load_all()
    if args.markdown:
        for n, ob in REGISTRY.items():
            wrong = "; ".join(f"`{k}`: {v}" for k, v in ob.variants.items())
            print(f"### `{n}` ({ob.kind}, {ob.solver})\n")
            print(f"{ob.statement[0].upper()}{ob.statement[1:]}.\n")
            print(f"*Assumptions:* {ob.assumptions}.\n")
            print(f"*Wrong variant refuted:* {wrong}.\n")
        return 0
    names = [n for n in REGISTRY if args.k in n]
    jobs: list[tuple[str, str | None]] = [(n, None) for n in names]
    if args.variants:
        jobs += [(n, v) for n in names for v in REGISTRY[n].variants]
    t0 = time.perf_counter()
    if args.j > 1:
        with ProcessPoolExecutor(max_workers=args.j) as ex:
            results = list(ex.map(_run_one, jobs))
    else:
        results = [_run_one(job) for job in jobs]
    wall = time.perf_counter() - t0
    w = max((len(n) for n in names), default=10)
    print(f"{'obligation':<{w}}  {'kind':<11}  {'solver':<9}  {'status':<8}  {'seconds':>7}")
    print("-" * (w + 44))
    failed = 0
    for name, variant, out, secs in results:
        ob = REGISTRY[name]
        if variant is None:
            ok = out.proved
            label = name
            status = out.status
        else:
            ok = out.status == "refuted"
            label = f"  wrong: {variant}"
            status = "refuted" if ok else f"NOT REFUTED ({out.status})"
        failed += not ok
        line = f"{label:<{w}}  {ob.kind:<11}  {ob.solver:<9}  {status:<8}  {secs:7.2f}"
        if not ok:
            line += f"   <-- {out.detail}"
        print(line)
    total = len(results)
    print("-" * (w + 44))
    print(f"{total - failed} of {total} as expected, {failed} failed, {wall:.1f} s wall")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
