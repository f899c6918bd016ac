"""``make demo``: the project's main job, the evaluation report on the shipped checkpoints.

    python -m examples.demo            # the full protocol of the paper's section VI-B
    python -m examples.demo --quick    # a small budget, labelled QUICK in the report

A short scripted tour of the shield (``examples/scripted_demo.py``, one scene) is printed first and
kept as the report's preface; then :func:`examples.report.make_report` evaluates the rule-based
policy and whichever of ``checkpoints/iqn`` and ``checkpoints/dqn`` exist and writes ``report/``
(``REPORT.md``, ``results.json``, figures, an episode GIF). ``SHIELD_REPORT_TINY=1`` shrinks the
budget further (tests); it runs the same code.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
from pathlib import Path

from examples import report, scripted_demo


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m examples.demo", description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="a shorter run (labelled QUICK in the report)")
    parser.add_argument("--checkpoints", type=Path, default=Path("checkpoints"))
    parser.add_argument("--out", type=Path, default=Path("report"))
    parser.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        scripted_demo.main(quick=True)
    tour = buf.getvalue().strip()
    print("Scripted tour of the shield (examples/scripted_demo.py, first scene):")
    print(tour)
    print()
    sys.stdout.flush()
    preface = "## Preface: the shield on one scripted scene\n\n```\n" + tour + "\n```"
    budget = report.budget_from_env(report.QUICK if args.quick else report.FULL)
    report.make_report(
        args.checkpoints,
        args.out,
        budget=budget,
        workers=args.workers,
        progress=not args.no_progress,
        preface=preface,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
