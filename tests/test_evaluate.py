"""examples/evaluate.py: the seeded benchmark, its metrics, determinism across workers, the CLI."""

from __future__ import annotations

import json

import pytest
import torch

from examples.evaluate import (
    HIST_EDGES,
    EvalSpec,
    agent_observation_space,
    checkpoint_info,
    episode_seed,
    evaluate,
    evaluate_inline,
    main,
    run_many,
)

torch.set_num_threads(1)
SHORT = {"time_limit": 5.0}  # short episodes: the tests check the pipeline, not the policies


def make_checkpoint(directory, agent="iqn"):
    """An untrained (small) network saved in the checkpoint format of examples/agents."""
    from examples.agents import AGENTS
    from examples.agents.checkpoint import save_checkpoint
    from examples.agents.encoder import obs_signature

    space = agent_observation_space()
    cls, cfg_cls = AGENTS[agent]
    torch.manual_seed(0)
    cfg = cfg_cls(hidden=16, rho_hidden=32, features=16)
    net = cls(5, 3, cfg)
    return save_checkpoint(
        directory,
        agent=agent,
        hyperparams=cfg,
        obs_signature=obs_signature(space),
        seed=0,
        step=0,
        model_state=net.online.state_dict(),
    )


def strip(res):
    return json.loads(json.dumps({k: v for k, v in res.items() if k != "wall_s"}))


def test_same_seed_same_numbers_across_workers_and_seeds_differ():
    spec = EvalSpec(policy="rule", episodes=4, seed=3, env=SHORT)
    one = evaluate(spec, workers=1, progress=False)
    other = EvalSpec(policy="rule", episodes=4, seed=4, env=SHORT)
    # one pool for two specs, two workers: the same numbers as in-process
    two, different = run_many([spec, other], workers=2, progress=False)
    assert strip(one) == strip(two)
    assert [r["seed"] for r in one["records"]] == [episode_seed(3, i) for i in range(4)]
    keys = ("p_new", "mu", "sigma", "p_coop", "sigma_d", "steps", "sum_abs_jerk")
    assert [[r[k] for k in keys] for r in one["records"]] != [
        [r[k] for k in keys] for r in different["records"]
    ]


def test_one_evaluator_inline_equals_the_pool():
    """Training's in-process evaluation (an in-memory policy) and the pool of run_many give the
    same summary for the same spec: one evaluator."""
    from examples.agents.rule_based import RuleBasedPolicy

    spec = EvalSpec(policy="rule", episodes=3, seed=100, env=SHORT)
    assert strip(evaluate_inline(spec, RuleBasedPolicy())) == strip(
        run_many([spec], workers=1, progress=False)[0]
    )


def test_checkpoint_for_an_older_observation_is_reported_cleanly(tmp_path):
    """A checkpoint trained before the policy mask joined the observation is refused with a
    message that says so (the report leaves the agent out), not a traceback."""
    from examples.agents import AGENTS
    from examples.agents.checkpoint import save_checkpoint
    from examples.agents.encoder import obs_signature
    from examples.sim import OccludedIntersectionEnv

    cls, cfg_cls = AGENTS["dqn"]
    cfg = cfg_cls(hidden=16, rho_hidden=32, features=16, mask_input=False)
    save_checkpoint(
        tmp_path / "old",
        agent="dqn",
        hyperparams=cfg,
        obs_signature=obs_signature(OccludedIntersectionEnv(policy_mask=False).observation_space),
        seed=0,
        step=0,
        model_state=cls(5, 3, cfg).online.state_dict(),
    )
    ok, msg = checkpoint_info("dqn", tmp_path / "old")
    assert not ok and "older version of the agents" in msg and "retrain" in msg and "policy_mask" in msg


def test_benchmark_layout_and_metrics():
    res = evaluate(EvalSpec(policy="rule", episodes=6, seed=0, env=SHORT), workers=1, progress=False)
    recs = res["records"]
    assert [r["scenario"] for r in recs] == ["crossing", "merging"] * 3
    for r in recs:  # the random-configuration set of VI-B
        assert r["sigma_d"] in (0.0, 1.0, 2.0) and r["sigma_v"] == 2 * r["sigma_d"]
        assert r["p_coop"] in (0.1, 0.4, 0.7)
    for key in (
        "crossing_time",
        "j_interference",
        "mean_abs_jerk",
        "success_rate",
        "timeouts",
        "collisions",
        "follower_contacts",
        "unverified_steps",
        "episodes",
        "records",
        "jerk_histogram",
    ):
        assert key in res
    n = len(recs)
    assert res["episodes"] == n == 6
    assert res["j_interference"] == pytest.approx(sum(r["sum_sq_emergency_jerk"] for r in recs) / n)
    assert res["success_rate"] == sum(r["goal"] for r in recs) / n
    assert res["timeouts"] == sum(r["timeout"] for r in recs)
    assert sum(res["jerk_histogram"]["counts"]) == res["steps"] == sum(r["steps"] for r in recs)
    assert res["mean_abs_jerk"] == pytest.approx(sum(r["sum_abs_jerk"] for r in recs) / res["steps"])
    goals = [r["time"] for r in recs if r["goal"]]
    assert res["crossing_time"] == (pytest.approx(sum(goals) / len(goals)) if goals else None)
    assert res["collisions"] == 0


def test_fixed_noise_cooperation_and_jerk_limit():
    spec = EvalSpec(policy="rule", episodes=4, seed=1, sigma_d=2.0, p_coop=0.7, j_emg=1.0, env=SHORT)
    res = evaluate(spec, workers=1, progress=False)
    assert all(r["sigma_d"] == 2.0 and r["sigma_v"] == 4.0 and r["p_coop"] == 0.7 for r in res["records"])
    counts = res["jerk_histogram"]["counts"]
    centres = [(a + b) / 2 for a, b in zip(HIST_EDGES[:-1], HIST_EDGES[1:], strict=True)]
    # emergency jerks stay within j_emg = 1; only the RL actions (+-1.5) may exceed it
    assert all(c == 0 for x, c in zip(centres, counts, strict=True) if abs(x) > 1.5 + 1e-9)
    with pytest.raises(ValueError, match="checkpoint"):
        EvalSpec(policy="iqn", episodes=1)


def test_command_line_with_a_learned_policy(tmp_path, capsys):
    ck = make_checkpoint(tmp_path / "iqn")
    out = tmp_path / "iqn.json"
    argv = [
        "--policy",
        "iqn",
        "--checkpoint",
        str(ck),
        "--alpha",
        "0.3",
        "--sigma-d",
        "1",
        "--episodes",
        "2",
        "--seed",
        "5",
        "--json",
        str(out),
        "--workers",
        "1",
        "--no-progress",
        "--env",
        json.dumps(SHORT),
    ]
    assert main(argv) == 0
    res = json.loads(out.read_text())
    assert res["spec"]["policy"] == "iqn" and res["spec"]["alpha"] == 0.3 and res["episodes"] == 2
    assert '"j_interference"' in capsys.readouterr().out
    # a damaged checkpoint is refused with a message, not a traceback
    (ck / "model.pt").write_bytes(b"garbage")
    with pytest.raises(SystemExit, match="cannot use"):
        main(argv)
