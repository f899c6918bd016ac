"""examples/report.py and examples/demo.py: the report end to end, missing checkpoints, criteria."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from examples import report
from tests.test_evaluate import make_checkpoint

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]
FILES = ("REPORT.md", "results.json", "all_eval.png", "alpha_noise_cost.png", "time_jerk.png", "episode.gif")


def test_demo_quick_end_to_end_with_checkpoints(tmp_path):
    ckpts = tmp_path / "checkpoints"
    make_checkpoint(ckpts / "iqn", "iqn")
    make_checkpoint(ckpts / "dqn", "dqn")
    out = tmp_path / "report"
    env = {**os.environ, "SHIELD_REPORT_TINY": "1", "PYTHONPATH": str(REPO)}
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "examples.demo",
            "--quick",
            "--checkpoints",
            str(ckpts),
            "--out",
            str(out),
            "--workers",
            "2",
            "--no-progress",
        ],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    for name in (*FILES, "scenarios_nice.png"):
        assert (out / name).stat().st_size > 0, name
    md = (out / "REPORT.md").read_text()
    assert "QUICK" in md and "Table I" in md and "scripted scene" in md
    assert "IQN speed" in md and "not evaluated" not in md.lower()
    assert "Unverified steps per configuration" in md
    results = json.loads((out / "results.json").read_text())
    assert [c["criterion"] for c in results["criteria"]] == list(report.CRITERIA)  # all seven
    assert all(c["status"] in ("holds", "fails", "n/a") for c in results["criteria"])
    for c in results["criteria"]:
        assert f"| {c['criterion']} | **{c['status']}** |" in md
    policies = {e["spec"]["policy"] for e in results["evaluations"]}
    assert policies == {"iqn", "dqn", "rule"}
    assert "Rule-based" in proc.stdout and "report:" in proc.stdout
    # issue 11: raw against tracked, and the unverified steps of the tracked evaluations
    assert "Raw against tracked perception" in md
    (entry,) = results["layout"]["tracking"].values()
    ev = results["evaluations"]
    assert ev[entry["raw"]]["spec"]["env"]["tracker"] is False
    assert "tracker" not in ev[entry["tracked"]]["spec"]["env"]
    assert "unverified steps, tracked evaluations:" in proc.stdout
    # REPORT.md is rendered from results.json alone: deleted, it comes back identical
    (out / "REPORT.md").unlink()
    (out / "all_eval.png").unlink()
    rerun = subprocess.run(
        [sys.executable, "-m", "examples.report", "--render-only", "--out", str(out)],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    assert (out / "REPORT.md").read_text() == md and (out / "all_eval.png").stat().st_size > 0
    assert json.loads((out / "results.json").read_text()) == results


def test_missing_or_broken_checkpoints_fall_back_to_rule_based(tmp_path):
    ckpts = tmp_path / "checkpoints"
    (ckpts / "dqn").mkdir(parents=True)  # an empty directory: not a checkpoint
    out = tmp_path / "report"
    budget = report.tiny(report.QUICK)
    results = report.make_report(ckpts, out, budget=budget, workers=1, progress=False)
    for name in FILES:
        assert (out / name).stat().st_size > 0, name
    assert not (out / "scenarios_nice.png").exists()
    md = (out / "REPORT.md").read_text()
    assert "checkpoints/iqn` is missing" in md and "unusable" in md
    assert "**Not evaluated: IQN, DQN**" in md
    assert "skipped: needs the IQN checkpoint" in md
    assert {e["spec"]["policy"] for e in results["evaluations"]} == {"rule"}
    status = {c["criterion"]: c["status"] for c in results["criteria"]}
    assert status["DQN slowest"] == "n/a" and status["zero collisions with modelled vehicles"] == "holds"


def test_checkpoint_for_an_older_observation_is_left_out_with_a_clear_note(tmp_path, capsys):
    """The shipped checkpoints of an older observation (no policy mask) do not crash the report:
    the agent is left out and the report says it must be retrained."""
    from examples.agents import AGENTS
    from examples.agents.checkpoint import save_checkpoint
    from examples.agents.encoder import obs_signature
    from examples.sim import OccludedIntersectionEnv

    ckpts = tmp_path / "checkpoints"
    cls, cfg_cls = AGENTS["iqn"]
    cfg = cfg_cls(hidden=16, rho_hidden=32, features=16, mask_input=False)
    save_checkpoint(
        ckpts / "iqn",
        agent="iqn",
        hyperparams=cfg,
        obs_signature=obs_signature(OccludedIntersectionEnv(policy_mask=False).observation_space),
        seed=0,
        step=0,
        model_state=cls(5, 3, cfg).online.state_dict(),
    )
    make_checkpoint(ckpts / "dqn", "dqn")
    out = tmp_path / "report"
    results = report.make_report(ckpts, out, budget=report.tiny(report.QUICK), workers=1, progress=False)
    md = (out / "REPORT.md").read_text()
    assert "**Not evaluated: IQN**" in md and "older version of the agents" in md and "retrain" in md
    printed = capsys.readouterr().out  # make demo says so too, one line per agent
    assert "IQN checkpoint:" in printed and "older version of the agents" in printed
    assert "DQN checkpoint:" in printed
    assert {e["spec"]["policy"] for e in results["evaluations"]} == {"dqn", "rule"}


def fake(time, j, jerk=1.0, success=1.0):
    return {
        "crossing_time": time,
        "j_interference": j,
        "mean_abs_jerk": jerk,
        "collisions": 0,
        "episodes": 30,
        "steps": 1000,
        "follower_contacts": 0,
        "unverified_steps": 0,
        "success_rate": success,
    }


def paper_results():
    """The paper's Table I as results (IQN alpha 1 = its speed row, 0.1 = its comfort row)."""
    budget = report.Budget(
        alphas=(0.1, 0.5, 1.0),
        configs=report.TABLE_CONFIGS[:3],
        noise_levels=(),
        jerk_limits=(),
        tracking_levels=(),
    )
    plan, layout = report.build_plan(budget, {"iqn": "x", "dqn": "y"})
    ev = [None] * len(plan.specs)
    for c, (_name, entries) in enumerate(layout["table"].items()):
        p = {k: v[c] for k, v in report.PAPER_TABLE.items()}
        for key, i in entries.items():
            if key.startswith("iqn:"):
                a = float(key[4:])
                t, j = p["IQN speed"] if a == 1.0 else p["IQN comfort"] if a == 0.1 else (10.5, 30.0)
                ev[i] = fake(t, j, jerk=0.5 + a)
            else:
                ev[i] = fake(*p["DQN" if key == "dqn" else "Rule-based"])
    return ev, layout


def status_of(ev, layout):
    return {c["criterion"]: c["status"] for c in report.criteria(ev, report.table_rows(ev, layout), layout)}


def test_the_paper_numbers_satisfy_every_criterion_and_each_can_fail():
    ev, layout = paper_results()
    rows = report.table_rows(ev, layout)
    first = next(iter(rows.values()))
    assert first["IQN speed"]["alpha"] == 1.0 and first["IQN comfort"]["alpha"] == 0.1
    crit = report.criteria(ev, rows, layout)
    assert [c["criterion"] for c in crit] == list(report.CRITERIA)
    assert all(c["status"] == "holds" for c in crit), crit
    name = next(iter(layout["table"]))
    entries = layout["table"][name]
    # each criterion fails on the numbers that contradict it
    broken = {
        report.CRITERIA[0]: lambda e: e[entries["dqn"]].update(success_rate=0.9),
        report.CRITERIA[1]: lambda e: e[entries["rule"]].update(collisions=1),
        report.CRITERIA[2]: lambda e: e[entries["rule"]].update(crossing_time=30.0),
        report.CRITERIA[3]: lambda e: e[entries["dqn"]].update(crossing_time=8.0),
        report.CRITERIA[4]: lambda e: e[entries["iqn:1"]].update(j_interference=50.0),
        report.CRITERIA[5]: lambda e: e[entries["iqn:0.1"]].update(j_interference=30.0),
    }
    for criterion, damage in broken.items():
        e = [dict(x) for x in ev]
        damage(e)
        assert status_of(e, layout)[criterion] == "fails", criterion
    # the alpha trends are decided on the last configuration: time rising with alpha fails it
    last = layout["table"][list(layout["table"])[-1]]
    e = [dict(x) for x in ev]
    for k, t in (("iqn:0.1", 9.0), ("iqn:0.5", 10.0), ("iqn:1", 11.0)):
        e[last[k]]["crossing_time"] = t
    assert status_of(e, layout)[report.CRITERIA[6]] == "fails"


def test_iqn_rows_pick_among_alphas_that_reach_the_goal():
    """An alpha that rarely crosses does not win the speed row on its few easy crossings, nor the
    comfort row on standing still."""
    ev, layout = paper_results()
    entries = next(iter(layout["table"].values()))
    ev[entries["iqn:0.5"]] = fake(5.0, 0.0, success=0.2)
    rows = report.table_rows(ev, layout)
    first = next(iter(rows.values()))
    assert first["IQN speed"]["alpha"] == 1.0 and first["IQN comfort"]["alpha"] == 0.1
    # and when none reaches 95 %, the ones with the highest share compete
    for k in ("iqn:0.1", "iqn:1"):
        ev[entries[k]] = dict(ev[entries[k]], success_rate=0.5)
    first = next(iter(report.table_rows(ev, layout).values()))
    assert {first["IQN speed"]["alpha"], first["IQN comfort"]["alpha"]} <= {0.1, 1.0}


def test_spearman_averages_ties_against_the_textbook_formula():
    """Equal values share their mean rank (an all-zero J_int has no correlation with alpha, not
    the +1 that ranking ties in list order gives); checked against 1 - 6 sum d^2 / (n (n^2 - 1))
    on tie-free data and against hand-computed mid-ranks with ties."""
    assert report._spearman([0.1, 0.5, 1.0], [0.0, 0.0, 0.0]) is None
    x = [0.1, 0.2, 0.3, 0.4, 0.5]
    y = [3.0, 1.0, 4.0, 1.5, 9.0]
    d = [1 - 3, 2 - 1, 3 - 4, 4 - 2, 5 - 5]  # rank differences
    assert report._spearman(x, y) == pytest.approx(1 - 6 * sum(v * v for v in d) / (5 * 24))
    # ties: y ranks (1.5, 1.5, 3, 4.5, 4.5); inf counts as the largest
    r = report._spearman(x, [2.0, 2.0, 5.0, math.inf, math.inf])
    rx, ry = [1, 2, 3, 4, 5], [1.5, 1.5, 3, 4.5, 4.5]
    assert r == pytest.approx(float(np.corrcoef(rx, ry)[0, 1]))


def test_tracked_unverified_counts_every_evaluation_but_the_raw_side():
    budget = report.Budget(
        alphas=(1.0,),
        configs=report.TABLE_CONFIGS[:1],
        noise_levels=(2.0,),
        jerk_limits=(),
        tracking_levels=(2.0,),
    )
    plan, layout = report.build_plan(budget, {"dqn": "y"})
    raw, tracked = layout["tracking"]["2"]["raw"], layout["tracking"]["2"]["tracked"]
    assert dict(plan.specs[raw].env) == {"tracker": False} and plan.specs[tracked].env == ()
    assert tracked == layout["noise"]["2"]["rule"]  # the same evaluation, evaluated once
    ev = [dict(unverified_steps=1) for _ in plan.specs]
    ev[raw]["unverified_steps"] = 100
    assert report.tracked_unverified(ev, layout) == (len(plan.specs) - 1, len(plan.specs) - 1)
