"""Command line: ``python -m shield check SCENE.json`` and ``python -m shield fuzz``.

``check SCENE.json [--config CONFIG.json] [--jerk J]``
    Prints the verdicts as JSON: the safe actions, each action's verdict
    (``Verdict.to_dict()``: maneuver, margins, witnesses, reasons), the reasons by action, the
    PSS verdict of the state itself and the emergency action. ``--jerk`` checks that one jerk
    instead of the configured actions. ``SCENE.json`` may be ``-`` (standard input) or a
    counterexample record written by ``fuzz --out`` (its ``scene`` and ``shield_config`` are
    used), or a tracked record (``{"config": ..., "steps": [{"scene": ..., "executed_jerk":
    ...}, ...]}``, written by ``fuzz --noise fresh --out``): its measurements are replayed
    through a ``shield.Tracker`` and the last tracked scene is checked (the report adds
    ``tracked``: that scene, the hidden tracks and the inconsistencies). Input the shield
    cannot check: exit status 2, the ``ShieldInputError`` message on standard error.

``fuzz --budget S --seed S [--config CONFIG.json] [--jobs N] [--dask ADDRESS] [--out DIR] [--noise fresh]``
    Runs the closed-loop falsification campaign of :mod:`shield.testing.falsify` against the installed
    shield (random scenes, scenes on the shield's own decision boundary, noisy re-observation)
    with a progress bar (when tqdm is installed), prints the scenes tried, decisions checked,
    collisions, margin violations and unverified emergencies, and the first counterexample as a
    JSON scene (exit status 1; 0 when none was found). ``--out DIR`` writes each counterexample
    record (scene, jerk, world, seed and index to replay it) as its own JSON file in DIR.
    ``--noise fresh``: every closed loop observes with fresh truncated-normal k-sigma noise
    at every step, with visibility that shrinks behind seen vehicles and comes back, through a
    ``shield.Tracker``; a run fails on any unverified emergency after a PSA start (and on every
    promise of the consistent modes); its records are tracked records (see ``check``).
    ``--dask local`` runs the ``--jobs`` partitions as tasks on a ``distributed.LocalCluster``,
    ``--dask tcp://HOST:PORT`` on a running Dask scheduler (``--jobs`` then defaults to the
    cluster's worker threads): the same scenes, counterexamples and totals as ``--jobs`` for the
    same seed, partition count and ``--max-scenes`` (:mod:`shield.testing.dask_campaign`; needs the
    ``dask`` extra, imported only then).

Exit status: 0 = done (``check``: verdicts printed; ``fuzz``: no counterexample), 1 = ``fuzz``
found a counterexample, 2 = usage or input error (bad arguments, a file that cannot be read,
is not UTF-8, is not JSON, nests too deeply, holds an integer too large, or a scene the shield
cannot check): a one-line message on standard error, never a traceback; 3 = an internal error
(a bug: please report it with the input).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import sys
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from . import verifier as _verifier
from .errors import ShieldInputError
from .types import DEFAULT_CONFIG, Config, Scene, json_safe

if TYPE_CHECKING:  # the engine (shield.testing.falsify) is imported only by the commands that run it
    from .testing import falsify

EXIT_OK, EXIT_COUNTEREXAMPLE, EXIT_INPUT, EXIT_INTERNAL = 0, 1, 2, 3
FRESH_KINDS = (("random", 0.55), ("boundary", 0.45))  # fuzz --noise fresh: every run tracked


def _dump(obj: Any) -> str:
    """JSON text of ``obj``; infinities as ``"inf"`` (the package's one convention)."""
    return json.dumps(json_safe(obj), indent=2, allow_nan=False)


class _InputError(Exception):
    """Unreadable input (file, encoding, JSON): exit status 2 like a ShieldInputError."""


def _no_constant(name: str) -> Any:
    raise ValueError(f'{name} is not JSON (write infinities as "inf"; a NaN is no number)')


def parse_json(text: bytes | str, source: str = "input") -> Any:
    """Parse JSON strictly: UTF-8 only, no ``NaN`` / ``Infinity`` literals; every failure
    (bad encoding, bad syntax, nesting too deep for the parser, an integer with too many
    digits) is an ``_InputError`` with a one-line message naming ``source``."""
    try:
        if isinstance(text, bytes):
            text = text.decode("utf-8")
        return json.loads(text, parse_constant=_no_constant)
    except UnicodeDecodeError as exc:
        raise _InputError(f"{source}: not UTF-8 text (byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        where = f"line {exc.lineno}, column {exc.colno}"
        raise _InputError(f"{source}: invalid JSON: {exc.msg} ({where})") from None
    except RecursionError:
        raise _InputError(f"{source}: invalid JSON: nested too deeply") from None
    except ValueError as exc:  # too many digits in an integer, NaN / Infinity literals
        raise _InputError(f"{source}: invalid JSON: {str(exc).splitlines()[0]}") from None


def _load_json(path: str) -> Any:
    try:
        if path == "-":
            data = sys.stdin.buffer.read()
        else:
            with open(path, "rb") as f:
                data = f.read()
    except OSError as exc:
        raise _InputError(f"{path}: {exc.strerror or exc}") from None
    return parse_json(data, path)


def _load_config(path: str | None) -> Config | None:
    if path is None:
        return None
    data = _load_json(path)
    if not isinstance(data, dict):
        raise ShieldInputError("config", "expected a JSON object")
    return Config.from_dict(data)


def check_report(scene: Scene, config: Config, jerk: float | None = None) -> dict[str, Any]:
    """The JSON report of ``check`` (a dict)."""
    jerks = [jerk] if jerk is not None else list(config.actions)
    verdicts = [_verifier.check(scene, j, config) for j in jerks]
    em = _verifier.emergency_action(scene, config)
    state = _verifier.explain_state(scene, config)
    return {
        "safe_actions": list(_verifier.safe_actions(scene, config)),
        "checked": jerks,
        "verdicts": [v.to_dict() for v in verdicts],
        "reasons": {repr(j): list(v.reasons) for j, v in zip(jerks, verdicts, strict=True)},
        "state": {
            "pss": state.safe,
            "maneuver": state.maneuver,
            "reasons": list(state.reasons),
            "verdict": state.to_dict(),
        },
        "emergency_action": {"jerk": em.jerk, "verified": em.verified, "reason": em.reason},
    }


def _cmd_check(args: argparse.Namespace) -> int:
    data = _load_json(args.scene)
    config = _load_config(args.config)
    if isinstance(data, dict) and "steps" in data and "ego" not in data:  # a tracked record
        from .testing import falsify

        record_config, steps = falsify.tracked_record(data)
        config = config or record_config
        tracker, tracked = falsify.replay_tracked(config, steps)
        report = check_report(tracked[-1], config, args.jerk)
        report["tracked"] = {
            "steps": len(steps),
            "scene": tracked[-1].to_dict(),
            "inconsistencies": tracker.inconsistencies,
            "hidden": [[lane, vid] for lane, vid in tracker.hidden],
        }
        print(_dump(report))
        return 0
    if isinstance(data, dict) and "scene" in data and "ego" not in data:  # a fuzz counterexample
        if config is None and isinstance(data.get("shield_config"), dict):
            config = Config.from_dict(data["shield_config"])
        data = data["scene"]
    if not isinstance(data, dict):
        raise ShieldInputError("scene", "expected a JSON object")
    scene = Scene.from_dict(data)
    print(_dump(check_report(scene, config or DEFAULT_CONFIG, args.jerk)))
    return 0


def _progress_bar(enabled: bool, budget: float) -> Any:
    if not enabled:
        return None
    try:
        from tqdm import tqdm  # type: ignore[import-untyped,unused-ignore]
    except ImportError:  # tqdm is optional: no bar
        return None
    return tqdm(
        total=round(budget, 1),
        unit="s",
        desc="fuzz",
        file=sys.stderr,
        bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s {postfix}",
    )


def _cmd_fuzz(args: argparse.Namespace) -> int:
    from .testing import falsify

    config = _load_config(args.config)
    if not 0.0 < args.budget < math.inf:  # NaN fails too (it would run forever)
        raise ShieldInputError("--budget", f"must be a positive finite number of seconds, got {args.budget}")
    if args.seed < 0:
        raise ShieldInputError("--seed", f"must be >= 0, got {args.seed}")
    if args.jobs is not None and args.jobs < 1:
        raise ShieldInputError("--jobs", f"must be >= 1, got {args.jobs}")
    if args.dask is not None and not (args.dask == "local" or "://" in args.dask):
        raise ShieldInputError(
            "--dask", f"must be 'local' or a scheduler address tcp://HOST:PORT, got {args.dask!r}"
        )
    if args.max_scenes is not None and args.max_scenes < 1:
        raise ShieldInputError("--max-scenes", f"must be >= 1, got {args.max_scenes}")
    bar = _progress_bar(not args.no_progress, args.budget)
    base: dict[str, Any] = {
        "seed": args.seed,
        "budget": args.budget,
        "config": config,
        "max_scenes": args.max_scenes,
        "stop_at_first": args.stop_at_first,
    }
    if args.noise == "fresh":  # every run observes with fresh noise, through a shield.Tracker
        base["kinds"] = FRESH_KINDS
        base["modes"] = ("tracked",)
    t0 = time.monotonic()

    def advance() -> None:
        if bar is not None:
            bar.update(max(0.0, min(round(time.monotonic() - t0, 1), bar.total) - bar.n))

    def tick(stats: falsify.CampaignStats) -> None:
        if bar is not None:
            bar.set_postfix(
                scenes=stats.scenes, decisions=stats.decisions, failed=stats.failed_runs, refresh=False
            )
            advance()

    jobs = args.jobs if args.jobs is not None or args.dask is not None else 1
    if args.dask is not None:
        from .testing import dask_campaign  # Dask is imported only here

        def tick_tasks(done: int, parts: int) -> None:
            if bar is not None:
                bar.set_postfix(tasks=f"{done}/{parts}", refresh=False)
                advance()

        result, jobs = dask_campaign.run_on_dask(args.dask, base, jobs, tick=tick_tasks)
    elif jobs == 1:
        result = falsify.run_campaign(progress=tick, **base)
    else:
        ctx = mp.get_context("spawn")
        with ctx.Pool(jobs) as pool:
            parts = falsify.partitions(base, jobs)
            pending = [pool.apply_async(falsify.campaign_worker, (part,)) for part in parts]
            while not all(p.ready() for p in pending):
                time.sleep(0.2)
                advance()
            result = falsify.merge_results([p.get() for p in pending])
    if bar is not None:
        bar.update(bar.total - bar.n)
        bar.close()
    where = f" on Dask ({args.dask})" if args.dask is not None else ""
    print(f"seed {args.seed}, budget {args.budget:g} s, {jobs} job(s), noise {args.noise}{where}")
    print(result.stats.summary())
    if args.out:
        _write_records(args.out, result.counterexamples)
    first = result.first
    if first is None:
        print("no counterexample found")
        return EXIT_OK
    print(
        f"first counterexample (scene {first.index} of seed {first.seed}, {first.mode} observations): "
        f"{first.kind}: {first.detail}"
    )
    if first.measurements is not None:
        print(f"({len(first.measurements)} tracked steps; --out writes them, check replays them)")
    print(
        f"the ego took jerk {first.jerk!r} at step {first.step} "
        f"({'PSA' if first.verified else 'not PSA'}) in:"
    )
    print(_dump(first.scene.to_dict()))
    if first.after is not None:
        print("(it led to a state with no PSA jerk; --out records it as 'after')")
    return EXIT_COUNTEREXAMPLE


def _write_records(directory: str, found: Sequence[falsify.Counterexample]) -> None:
    """One JSON file per counterexample in ``directory`` (created): the record that ``check``
    reads and ``tests/regressions/`` holds (adding a regression = copying a file there)."""
    import os

    try:
        os.makedirs(directory, exist_ok=True)
        for c in found:
            name = f"seed{c.seed}-scene{c.index}-{c.kind}.json"
            with open(os.path.join(directory, name), "w", encoding="utf-8") as f:
                f.write(_dump(c.to_dict()) + "\n")
    except OSError as exc:
        raise _InputError(f"--out {directory}: {exc.strerror or exc}") from None


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m shield", description="Proactive safety shield.")
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("check", help="verdicts on one scene, as JSON")
    c.add_argument("scene", metavar="SCENE.json", help="a scene (Scene.to_dict JSON), or - for stdin")
    c.add_argument("--config", metavar="CONFIG.json", help="a config (Config.to_dict JSON)")
    c.add_argument(
        "--jerk", type=float, metavar="J", help="check this jerk [m/s^3] instead of config.actions"
    )
    c.set_defaults(func=_cmd_check)
    f = sub.add_parser("fuzz", help="closed-loop falsification campaign against this shield")
    f.add_argument(
        "--budget", type=float, default=60.0, metavar="SECONDS", help="wall-clock budget (default 60)"
    )
    f.add_argument("--seed", type=int, default=0, metavar="S", help="campaign seed (default 0)")
    f.add_argument("--config", metavar="CONFIG.json", help="a fixed world config (default: random configs)")
    f.add_argument(
        "--jobs",
        type=int,
        default=None,
        metavar="N",
        help="partitions: worker processes, or Dask tasks with --dask (default 1; with --dask: the cluster's "
        "worker threads)",
    )
    f.add_argument(
        "--dask",
        metavar="ADDRESS",
        default=None,
        help="run on Dask: 'local' (a LocalCluster of N processes) or a scheduler's tcp://HOST:PORT",
    )
    f.add_argument("--max-scenes", type=int, default=None, metavar="N", help="stop after N scenes (per job)")
    f.add_argument("--stop-at-first", action="store_true", help="stop at the first counterexample")
    f.add_argument(
        "--out", metavar="DIR", help="write each counterexample record (JSON, readable by check) into DIR"
    )
    f.add_argument(
        "--noise",
        choices=("none", "fresh"),
        default="none",
        help="fresh: every run observes with fresh k-sigma noise each step and changing occlusion, "
        "through a shield.Tracker, and fails on any unverified emergency after a PSA start",
    )
    f.add_argument("--no-progress", action="store_true", help="no progress bar")
    f.set_defaults(func=_cmd_fuzz)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m shield`` (and the ``shield`` console script); returns the
    exit status (module docstring)."""
    args = _parser().parse_args(argv)  # usage errors exit 2 (argparse)
    try:
        return int(args.func(args))
    except (ShieldInputError, _InputError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: never a traceback as if it were the input's fault
        what = f"{type(exc).__name__}: {exc}".splitlines()[0]
        print(f"internal error (please report it with the input): {what}", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
