"""The mutant lab behind ``tests/emergency_mutation_scenes.json``: mutmut 3's own trampolined copy of
``shield/verifier.py`` (its generator, as ``sample.py`` uses it) in a scratch directory, with the
mutants switched in one process through ``MUTANT_UNDER_TEST``, so that a mutant of the emergency
search costs milliseconds per scene instead of a pytest run.

  python -m proofs.mutation.lab pick SEED N OUT.jsonl      per mutant (the search's mutants that
      sample-2026-12-22.txt names, then N more drawn with SEED): the first scene of the pool that
      kills it (emergency_action against emergency_oracle.brute_force; an exception or a call
      longer than 1 s counts as killed)
  python -m proofs.mutation.lab record OUT.jsonl LABEL ...  write the recorded set: the killing
      scenes of OUT.jsonl (and of KNOWN below), each LABEL as a budgeted scene, and the first scenes
      of the pool that make the set reach every end of an emergency call
  python -m proofs.mutation.lab kills NAMES.txt OUT.jsonl  tests/test_emergency_mutation.py's own
      test functions run in-process per mutant (a test longer than 20 s: a timeout)
  python -m proofs.mutation.lab costs NAMES.txt OUT.jsonl   per mutant, the scenes of the pool
      (boundary_scenes(1000 + c, 500), c = 0..19, too) on which emergency_action's cost
      (emergency_oracle.search_cost: PSA checks, probes) exceeds emergency_oracle.cost_bound of
      the unmutated cost, the answer unchanged (the largest excess first)
  python -m proofs.mutation.lab record-costs OUT.jsonl     write tests/emergency_cost_scenes.json:
      for each mutant of OUT.jsonl its two scenes of largest excess, with the unmutated costs

The pool: the drift states of ``emergency_oracle`` (and two 2e-9 below their threshold), the
benchmark's costliest scenes (``tests/emergency_worst_scenes.json``), then ``boundary_scenes(1000 +
c, 500)`` for c = 0, 1 (and 2, 3, 18 when recording). Needs mutmut 3.8.1 (``make mutation``
installs it). Run niced, one at a time, as for ``make mutation``.
"""

from __future__ import annotations

import importlib
import io
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
SEARCH = re.compile(
    r"^(xǁ_GridSearchǁ|xǁ_Probeǁ|x__continue_within_drift|x__continued_by|x__held_maneuvers|"
    r"x__drift_alternatives|x__drift_front|x__keeps|x__kept|x__need|x__allowance|x__stop_margins|"
    r"x__leave_margins|x__zones_held|x__held_within_drift|x__step_need|x__zone_need|x__end_|x__until|"
    r"x__first_stand|x__moves_from|x__go_time|x__moving|x__band|x__grid_sides|x__psa_alternatives|"
    r"x_emergency_action|x_emergency_candidates|x__fallback|x__leave_front_positive)"
)
# killed by scenes beyond the pick runs' pool (boundary_scenes(1000 + c, 500), c = 0..19, searched
# for these survivors of the pick record one by one): chunk 18, and chunk 2 for a search that
# skips the candidate after a predicted-accepted jerk (an answer that differs from the scan's)
KNOWN = [
    {"name": "x__continued_by__mutmut_45", "how": "TypeError", "scene": "b1018:25"},
    {"name": "xǁ_GridSearchǁ_side__mutmut_44", "how": "differs", "scene": "b1002:320"},
]


class Timeout(Exception):
    pass


def _alarm(*_: object) -> None:
    raise Timeout()


def scratch() -> Path:
    """A scratch copy of shield/ and tests/ with mutmut's mutated verifier.py in it."""
    work = Path(tempfile.mkdtemp(prefix="shield-lab."))
    shutil.copytree(ROOT / "shield", work / "shield")
    shutil.copytree(ROOT / "tests", work / "tests")
    (work / "setup.cfg").write_text("[mutmut]\nsource_paths = shield\n")
    src = work / "shield" / "verifier.py"
    out = io.StringIO()
    cwd = os.getcwd()
    os.chdir(work)  # mutmut reads its configuration from the working directory on import
    try:
        from mutmut.__main__ import write_all_mutants_to_file

        write_all_mutants_to_file(out=out, source=src.read_text(), filename=Path("shield/verifier.py"))
    finally:
        os.chdir(cwd)
    src.write_text(out.getvalue())
    return work


def names(work: Path) -> list[str]:
    text = (work / "shield" / "verifier.py").read_text()
    return re.findall(r"def (x\S*?__mutmut_\d+)\(", text)


def build_pool(chunks: list[int]) -> tuple[list[str], list[tuple[Any, Any]]]:
    import emergency_oracle as EO

    from shield import Config, Scene

    cfg = Config()
    labels: list[str] = []
    pool: list[tuple[Any, Any]] = []
    for i, sc in enumerate(EO.drift_scenes(6, seed=5)):
        labels.append(f"drift{i}")
        pool.append((sc, cfg))
    built: dict[str, Callable[[], Any]] = {
        "leave_tight": lambda: EO.on_threshold(lambda d: EO.leave_scene(6.0, -4.0, 18.0, d)),
        "leave_1e-12": lambda: EO.leave_scene(6.0, -4.0, 18.0, 1e-12),
        "leave_from_braking": lambda: EO.on_threshold(lambda d: EO.leave_scene(3.0, -8.0, 9.0, d)),
        "stop_tight": lambda: EO.on_threshold(lambda d: EO.stop_scene(9.0, -1.0, d)),
        "stop_1e-12": lambda: EO.stop_scene(9.0, -1.0, 1e-12),
        "stop_accelerating": lambda: EO.on_threshold(lambda d: EO.stop_scene(12.0, 2.0, d)),
        "front_tight": lambda: EO.on_threshold(lambda d: EO.front_scene(9.0, 1.0, d)),
        "leave_below_floor": lambda: EO.leave_scene(6.0, -4.0, 18.0, -2e-9),
        "stop_below_floor": lambda: EO.stop_scene(9.0, -1.0, -2e-9),
    }
    for k, f in built.items():
        labels.append(k)
        pool.append((f(), cfg))
    worst = json.loads((Path("tests") / "emergency_worst_scenes.json").read_text())
    wc = Config.from_dict(worst["config"])
    for c in worst["scenes"]:
        labels.append(f"bench{c['index']}")
        pool.append((Scene.from_dict(c["scene"]), wc))
    for c in chunks:
        for i, p in enumerate(EO.boundary_scenes(1000 + c, 500)):
            labels.append(f"b{1000 + c}:{i}")
            pool.append(p)
    return labels, pool


def activate(name: str) -> None:
    from shield import verifier

    os.environ["MUTANT_UNDER_TEST"] = f"shield.verifier.{name}" if name else ""
    for v in vars(verifier).values():
        if hasattr(v, "cache_clear"):
            v.cache_clear()


def agrees(scene: Any, cfg: Any) -> bool | str:
    from emergency_oracle import brute_force

    from shield import verifier

    try:
        want = brute_force(scene, cfg)
        ea = verifier.emergency_action(scene, cfg)
    except Timeout:
        raise
    except Exception as e:  # a mutant that raises is killed
        return type(e).__name__
    return (ea.jerk, ea.verified, ea.reason == "PSA") == (want[0], want[1], want[2] == "PSA")


def first_kill(name: str, pool: list[tuple[Any, Any]]) -> tuple[int | None, str]:
    activate(name)
    try:
        for i, (sc, cfg) in enumerate(pool):
            signal.setitimer(signal.ITIMER_REAL, 1.0)
            try:
                ok = agrees(sc, cfg)
            except Timeout:
                return i, "timeout"
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
            if ok is not True:
                return i, "differs" if ok is False else str(ok)
        return None, "survived"
    finally:
        activate("")


def pick(seed: int, n: int, out_path: str, work: Path) -> None:
    labels, pool = build_pool([0, 1])
    search = [m for m in names(work) if SEARCH.match(m)]
    sampled = (ROOT / "proofs" / "mutation" / "sample-2026-12-22.txt").read_text().split()
    first = [s.rpartition(".")[2] for s in sampled if s.startswith("shield.verifier.")]
    chosen = [m for m in first if m in set(search)]
    chosen += [m for m in random.Random(seed).sample(search, n) if m not in set(chosen)]
    with open(out_path, "w") as out:
        for m in chosen:
            t = time.time()
            i, how = first_kill(m, pool)
            scene = None if i is None else labels[i]
            row = {"name": m, "how": how, "scene": scene, "s": round(time.time() - t, 2)}
            out.write(json.dumps(row) + "\n")
            out.flush()


def record(in_path: str, budgeted: list[str]) -> None:
    from emergency_oracle import brute_force

    labels, pool = build_pool([0, 1, 2, 3, 18])
    by = dict(zip(labels, pool, strict=True))
    rows = [json.loads(line) for line in Path(in_path).read_text().splitlines()] + KNOWN
    kills: dict[str, list[str]] = {}
    for r in rows:
        if r["scene"] is not None:
            kills.setdefault(r["scene"], []).append(r["name"])
    for b in budgeted:
        kills.setdefault(b, [])

    def end(label: str) -> str:
        j, _, how = brute_force(*by[label])
        return how if how != "fallback" else ("leave" if j > 0 else "brake") + " fallback"

    order = [lb for lb in labels if lb in kills]
    have = {end(lb) for lb in order}
    for lb in labels:
        e = end(lb)
        if e not in have:
            have.add(e)
            order.append(lb)
            kills[lb] = []
        if len(have) == 5:
            break
    data = {
        "note": (
            "Recorded by measurement (proofs/mutation/lab.py; proofs/README.md, Mutation testing): each "
            "scene is the first of the lab's pool that kills the mutants listed with it (mutmut 3.8.1 "
            "names in shield/verifier.py as of 21 Dec 2026), or one that keeps the set reaching every end "
            "of an emergency call; 'budgeted': scenes where a certificate weakened on the safe side costs "
            "more than 40 PSA checks."
        ),
        "budgeted": budgeted,
        "scenes": [
            {"label": lb, "kills": sorted(kills[lb]), "scene": sc.to_dict(), "config": cfg.to_dict()}
            for lb in order
            for sc, cfg in [by[lb]]
        ],
    }
    (ROOT / "tests" / "emergency_mutation_scenes.json").write_text(json.dumps(data, indent=1) + "\n")
    print(len(order), "scenes", sorted(have))


def module_tests() -> Iterator[tuple[str, Callable[[], None]]]:
    import pytest

    mod = importlib.import_module("test_emergency_mutation")
    for name in sorted(vars(mod)):
        f = getattr(mod, name)
        if not name.startswith("test_"):
            continue
        if name == "test_states_built_on_a_threshold_continue_as_defined":
            for b in mod.BUILT:
                yield f"{name}[{b}]", (lambda b=b, f=f: f(b))
        elif "monkeypatch" in f.__code__.co_varnames[: f.__code__.co_argcount]:

            def run(f: Callable[[Any], None] = f) -> None:
                mp = pytest.MonkeyPatch()
                try:
                    f(mp)
                finally:
                    mp.undo()

            yield name, run
        else:
            yield name, f


def kills(names_path: str, out_path: str) -> None:
    def verdict(m: str) -> tuple[str, str | None]:
        activate(m)
        try:
            for tname, fn in module_tests():
                signal.setitimer(signal.ITIMER_REAL, 20.0)
                try:
                    fn()
                except Timeout:
                    return "timeout", tname
                except Exception as e:
                    return type(e).__name__, tname
                finally:
                    signal.setitimer(signal.ITIMER_REAL, 0)
            return "survived", None
        finally:
            activate("")

    assert verdict("") == ("survived", None), "the tests fail on the original"
    with open(out_path, "w") as out:
        for m in Path(names_path).read_text().split():
            t = time.time()
            how, where = verdict(m)
            row = {"name": m, "how": how, "test": where, "s": round(time.time() - t, 2)}
            out.write(json.dumps(row) + "\n")
            out.flush()


COST_CHUNKS = list(range(20))


def _excess(base: tuple[int, int], cost: tuple[int, int]) -> float:
    """How far ``cost`` exceeds the bound of ``base`` (> 1: the budget test fails), the larger of
    the two counts' ratios."""
    from emergency_oracle import cost_bound

    return max(c / max(1, cost_bound(b)) for b, c in zip(base, cost, strict=True))


def costs(names_path: str, out_path: str) -> None:
    from emergency_oracle import cost_bound, search_cost

    from shield import verifier

    labels, pool = build_pool(COST_CHUNKS)
    activate("")
    base = [search_cost(sc, cfg) for sc, cfg in pool]
    answers = [verifier.emergency_action(sc, cfg) for sc, cfg in pool]
    with open(out_path, "w") as out:
        for m in Path(names_path).read_text().split():
            activate(m)
            rows = []
            try:
                for i, (sc, cfg) in enumerate(pool):
                    cost = search_cost(sc, cfg)
                    if any(c > cost_bound(b) for b, c in zip(base[i], cost, strict=True)):
                        same = verifier.emergency_action(sc, cfg) == answers[i]
                        row = {"scene": labels[i], "base": base[i], "mutant": cost}
                        rows.append({**row, "same_answer": same})
            finally:
                activate("")
            rows.sort(key=lambda r: -_excess(r["base"], r["mutant"]))
            out.write(json.dumps({"name": m, "scenes": len(rows), "top": rows[:5]}) + "\n")
            out.flush()


def record_costs(in_path: str) -> None:
    from emergency_oracle import search_cost

    labels, pool = build_pool(COST_CHUNKS)
    by = dict(zip(labels, pool, strict=True))
    chosen: dict[str, dict[str, list[int]]] = {}
    for line in Path(in_path).read_text().splitlines():
        r = json.loads(line)
        for row in [x for x in r["top"] if x["same_answer"]][:2]:
            chosen.setdefault(row["scene"], {})[r["name"]] = row["mutant"]
    activate("")
    data = {
        "note": (
            "Recorded by measurement (python -m proofs.mutation.lab costs / record-costs; proofs/README.md, "
            "Mutation testing): emergency_action's cost on each scene (emergency_oracle.search_cost: the "
            "grid searches' predicate calls and probes, unmutated, at the tree of 21 Dec 2026) and what the "
            "listed mutants (mutmut 3.8.1 names in shield/verifier.py) cost there, their answers unchanged. "
            "A change that makes the search cost more than emergency_oracle.cost_bound of a recorded count "
            "fails the test: re-record only when that cost is understood and accepted."
        ),
        "scenes": [
            {
                "label": lb,
                "evaluations": cost[0],
                "probes": cost[1],
                "mutants": dict(sorted(chosen[lb].items())),
                "scene": by[lb][0].to_dict(),
                "config": by[lb][1].to_dict(),
            }
            for lb in labels
            if lb in chosen
            for cost in [search_cost(*by[lb])]
        ],
    }
    (ROOT / "tests" / "emergency_cost_scenes.json").write_text(json.dumps(data, indent=1) + "\n")
    print(len(data["scenes"]), "scenes")


def main(argv: list[str]) -> int:
    if os.environ.get("SHIELD_LAB") is None:  # set up the scratch copy, then run inside it
        work = scratch()
        env = {**os.environ, "SHIELD_LAB": str(work), "PYTHONPATH": f"{work}:{work / 'tests'}:{ROOT}"}
        argv = [str(Path(a).resolve()) if a.endswith((".jsonl", ".txt")) else a for a in argv]
        try:
            return subprocess.call([sys.executable, "-m", "proofs.mutation.lab", *argv], cwd=work, env=env)
        finally:
            shutil.rmtree(work, ignore_errors=True)
    signal.signal(signal.SIGALRM, _alarm)
    work = Path(os.environ["SHIELD_LAB"])
    cmd, args = argv[0], argv[1:]
    if cmd == "pick":
        pick(int(args[0]), int(args[1]), args[2], work)
    elif cmd == "record":
        record(args[0], args[1:])
    elif cmd == "kills":
        kills(args[0], args[1])
    elif cmd == "costs":
        costs(args[0], args[1])
    elif cmd == "record-costs":
        record_costs(args[0])
    else:
        print(__doc__)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
