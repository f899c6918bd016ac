"""examples/report.py and examples/demo.py: the report end to end, missing checkpoints, criteria."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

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
    assert "IQN speed" in md and "not evaluated" not in md
    results = json.loads((out / "results.json").read_text())
    assert {c["criterion"] for c in results["criteria"]} >= {
        "zero collisions with modelled vehicles",
        "DQN slowest",
    }
    policies = {e["spec"]["policy"] for e in results["evaluations"]}
    assert policies == {"iqn", "dqn", "rule"}
    assert "Rule-based" in proc.stdout and "report:" in proc.stdout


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
    assert "skipped: needs the IQN checkpoint" in md
    assert {e["spec"]["policy"] for e in results["evaluations"]} == {"rule"}
    status = {c["criterion"]: c["status"] for c in results["criteria"]}
    assert status["DQN slowest"] == "n/a" and status["zero collisions with modelled vehicles"] == "holds"


def fake(time, j, jerk=1.0):
    return {
        "crossing_time": time,
        "j_interference": j,
        "mean_abs_jerk": jerk,
        "collisions": 0,
        "episodes": 30,
        "follower_contacts": 0,
        "unverified_steps": 0,
        "success_rate": 1.0,
    }


def test_the_paper_numbers_satisfy_the_criteria():
    budget = report.Budget(
        alphas=(0.1, 0.5, 1.0), configs=report.TABLE_CONFIGS[:3], noise_levels=(), jerk_limits=()
    )
    plan, layout = report.build_plan(budget, {"iqn": "x", "dqn": "y"})
    res = {}
    for i, (_name, entries) in enumerate(layout["table"].items()):
        p = {k: v[i] for k, v in report.PAPER_TABLE.items()}
        for (pol, a), spec in entries.items():
            if pol == "iqn":
                t, j = p["IQN speed"] if a == 1.0 else p["IQN comfort"] if a == 0.1 else (10.5, 30.0)
                res[spec] = fake(t, j, jerk=0.5 + a)
            else:
                res[spec] = fake(*p["DQN" if pol == "dqn" else "Rule-based"])
    rows = report.table_rows(res, layout, plan)
    assert (
        rows[budget.configs[0][0]]["IQN speed"][1] == 1.0
        and rows[budget.configs[0][0]]["IQN comfort"][1] == 0.1
    )
    crit = report.criteria(res, rows, layout, plan)
    assert all(c["status"] == "holds" for c in crit), crit
    # and a rule-based policy that is not the fastest is caught
    rule = layout["table"][budget.configs[0][0]][("rule", 1.0)]
    res[rule] = fake(30.0, 83.59)
    status = {
        c["criterion"]: c["status"]
        for c in report.criteria(res, report.table_rows(res, layout, plan), layout, plan)
    }
    assert status["rule-based fastest with the largest J_interference"] == "fails"
    assert status["DQN slowest"] == "fails"
