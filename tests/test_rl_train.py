"""End-to-end training on the real simulator: learning, reproducibility, exact resume, CLI."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from examples.agents.checkpoint import CheckpointError, load_checkpoint
from examples.evaluate import evaluate_inline
from examples.train import RunSpec, eval_spec, main, make_agent, make_env, train, training_seed

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]

# A small easy fixed configuration: no occluders, no traffic, start at 0..4 m/s and a 7 s time
# limit (the training env crosses; the evaluation, examples.evaluate's, alternates crossing and
# merging). Driving off briskly reaches the goal (the rule-based policy: 22 of the 30 validation
# episodes), dithering does not (the random safe policy: 1 of 30), so success needs a learned,
# speed-seeking policy (measured after 2500 steps: IQN 11 of 30, DQN 22 of 30). A discount of
# 0.95 and a fast target sync make the tiny run learn it.
EASY = {
    "scenario": "crossing",
    "p_new": 0.0,
    "p_coop": 0.0,
    "sigma_d": 0.0,
    "occluder_p_near": 0.0,
    "occluder_p_far": 0.0,
    "time_limit": 7.0,
    "start_speed": [0.0, 4.0],
}
# The 7 s time limit binds here and the clock is not observed, so the time limit is kept a
# truncation (bootstrapped): as a terminal it makes values depend on unseen elapsed time.
TINY = {
    "learning_starts": 300,
    "eps_decay_steps": 1200,
    "target_every": 100,
    "lr": 1e-3,
    "gamma": 0.95,
    "timeout_is_terminal": False,
}


def eval_rows(out: Path) -> list[dict[str, str]]:
    with (out / "eval.csv").open() as f:
        return list(csv.DictReader(f))


# Seeds: the untrained network must fail (checked below) so that the test measures learning; the
# initial DQN of seed 0 happens to prefer accelerating everywhere (26 of 30 without training), so
# DQN uses seed 1 (0 of 30 untrained).
@pytest.mark.parametrize(("agent", "seed", "steps"), [("iqn", 0, 2500), ("dqn", 1, 2500)])
def test_tiny_training_run_beats_random_safe_policy(tmp_path, agent, seed, steps):
    spec = RunSpec(
        agent=agent,
        seed=seed,
        env_kwargs=EASY,
        overrides=TINY,
        eval_every=10**9,
        eval_episodes=30,
        eval_alphas=(1.0,),
        eval_env_kwargs=EASY,
    )
    # before training: the initial network is no better than the reference (learning is measured)
    env = make_env(spec.env_id, EASY, mode="eval", lam=1.0, j_emg=spec.eval_j_emg)
    torch.manual_seed(spec.seed)
    untrained = make_agent(spec, env.observation_space, 3)
    before = evaluate_inline(eval_spec(spec, agent, 0), lambda obs, mask: untrained.greedy(obs, 1.0, mask))[
        "success_rate"
    ]

    train(spec, steps, tmp_path, progress=False, checkpoint_every=10**9)
    rows = {r["policy"]: r for r in eval_rows(tmp_path)}
    random_safe = float(rows["random_safe"]["success_rate"])
    learned = float(rows[agent]["success_rate"])
    assert rows[agent]["step"] == str(steps)
    assert before < random_safe + 0.2, "the untrained agent must not pass already"
    assert learned >= random_safe + 0.2, f"{agent}: {learned:.2f} vs random safe {random_safe:.2f}"
    assert int(rows[agent]["collisions"]) == 0


SHORT = {"learning_starts": 100, "eps_decay_steps": 300, "target_every": 50, "buffer_size": 2000}


def test_same_seed_same_numbers_and_exact_resume(tmp_path):
    spec = RunSpec(
        agent="iqn",
        seed=7,
        env_kwargs=EASY,
        overrides=SHORT,
        eval_every=200,
        eval_episodes=1,
        eval_alphas=(0.5,),
        eval_env_kwargs=EASY,
    )
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    train(spec, 400, a, progress=False, baselines=False)
    train(spec, 400, c, progress=False, baselines=False)
    train(spec, 237, b, progress=False, baselines=False, checkpoint_every=10**9)  # stops mid-episode
    assert load_checkpoint(b / "checkpoint", with_resume=True).resume["episode_actions"], (
        "test needs a mid-episode stop"
    )
    train(spec, 400, b, progress=False, baselines=False, resume=True)
    ma, mb, mc = (load_checkpoint(d / "final").model for d in (a, b, c))
    for k in ma:
        assert torch.equal(ma[k], mc[k]), "same seed, same weights"
        assert torch.equal(ma[k], mb[k]), "a resumed run continues exactly"
    for name in ("episodes.csv", "updates.csv"):
        assert (a / name).read_text() == (c / name).read_text() == (b / name).read_text()
    # evaluation rows agree too (b has one extra evaluation where it stopped)
    ra, rb = eval_rows(a), [r for r in eval_rows(b) if r["step"] != "237"]
    assert ra == rb
    # another seed gives other numbers (the comparison above can fail)
    d = tmp_path / "d"
    train(RunSpec(**{**spec.__dict__, "seed": 8}), 200, d, progress=False, baselines=False)
    assert (d / "episodes.csv").read_text() != (a / "episodes.csv").read_text()[
        : len((d / "episodes.csv").read_text())
    ]


def test_resume_refuses_a_different_run_configuration(tmp_path):
    spec = RunSpec(agent="dqn", seed=1, env_kwargs=EASY, overrides=SHORT, eval_every=10**9, eval_episodes=1)
    train(spec, 150, tmp_path, progress=False, baselines=False)
    other = RunSpec(**{**spec.__dict__, "overrides": {**SHORT, "lr": 1e-2}})
    with pytest.raises(CheckpointError, match="another run configuration"):
        train(other, 300, tmp_path, progress=False, resume=True)
    with pytest.raises(CheckpointError, match="agent 'dqn', not 'iqn'"):
        train(RunSpec(**{**spec.__dict__, "agent": "iqn"}), 300, tmp_path, progress=False, resume=True)
    (tmp_path / "checkpoint" / "resume.pt").write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match="corrupt"):
        train(spec, 300, tmp_path, progress=False, resume=True)


def test_command_line(tmp_path, capsys):
    out = tmp_path / "run"
    args = [
        "--agent",
        "iqn",
        "--steps",
        "120",
        "--seed",
        "3",
        "--out",
        str(out),
        "--no-progress",
        "--env-kwargs",
        json.dumps(EASY),
        "--eval-every",
        "60",
        "--eval-episodes",
        "1",
        "--eval-alphas",
        "0.5,1",
        "--eval-env",
        json.dumps(EASY),
        "--set",
        "learning_starts=50",
        "--set",
        "buffer_size=500",
        "--checkpoint-every",
        "60",
    ]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["step"] == 120 and summary["speed"]["steps"] == 120
    for name in (
        "episodes.csv",
        "updates.csv",
        "eval.csv",
        "speed.json",
        "checkpoint/meta.json",
        "final/model.pt",
    ):
        assert (out / name).exists(), name
    meta = json.loads((out / "checkpoint" / "meta.json").read_text())
    assert meta["command"][-len(args) :] == args and meta["seed"] == 3 and meta["step"] == 120
    assert meta["hyperparameters"]["learning_starts"] == 50 and meta["hyperparameters"]["n_tau"] == 64
    head = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True
    ).stdout.strip()
    assert meta["git_revision"].startswith(head)
    assert {r["alpha"] for r in eval_rows(out) if r["policy"] == "iqn"} == {"0.5", "1"}
    with pytest.raises(SystemExit, match="already holds a run"):
        main(args)
    assert main([*args[:3], "180", *args[4:], "--resume"]) == 0  # continue to 180 steps
    assert json.loads(capsys.readouterr().out)["step"] == 180
    with pytest.raises(SystemExit, match="cannot resume"):
        main([*args[:3], "240", *args[4:-4], "--set", "learning_starts=51", "--resume"])
    with pytest.raises(SystemExit):
        main(["--agent", "iqn", "--steps", "10", "--out", str(out), "--set", "no_such_field=1"])


def test_module_entry_point_help():
    res = subprocess.run(
        [sys.executable, "-m", "examples.train", "--help"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0 and "--resume" in res.stdout and "--agent" in res.stdout
    assert np.isfinite(1.0)


@pytest.mark.parametrize("terminal", [True, False])
def test_time_limit_is_stored_as_terminal_only_when_configured(tmp_path, terminal):
    """timeout_is_terminal: the last transition of a timed-out episode has done = 1 (no
    bootstrap) with the option, done = 0 (a truncation, bootstrapped) without it."""
    env_kwargs = {**EASY, "time_limit": 0.9, "start_speed": [0.0, 0.0]}  # 3 steps, never the goal
    spec = RunSpec(
        agent="dqn",
        seed=3,
        env_kwargs=env_kwargs,
        overrides={**SHORT, "timeout_is_terminal": terminal},
        eval_every=10**9,
        eval_episodes=1,
        eval_alphas=(1.0,),
    )
    train(spec, 60, tmp_path, progress=False, baselines=False, checkpoint_every=60)
    with (tmp_path / "episodes.csv").open() as f:
        episodes = list(csv.DictReader(f))
    timed_out = [e for e in episodes if e["timeout"] == "1"]
    assert timed_out, "the test needs timed-out episodes"
    replay = load_checkpoint(tmp_path / "checkpoint", with_resume=True).replay
    dones = replay["arrays"]["dones"]
    ends = np.cumsum([int(e["length"]) for e in episodes]) - 1  # buffer index of each episode's end
    for e, end in zip(episodes, ends, strict=True):
        if e["timeout"] == "1":
            assert dones[end] == (1.0 if terminal else 0.0)
        else:
            assert dones[end] == 1.0  # the goal or an interference ends the episode
    assert not dones[np.setdiff1d(np.arange(len(dones)), ends)].any()


def test_snapshots_and_model_selection(tmp_path, capsys):
    """--snapshot-every writes loadable model-only snapshots; examples.select evaluates each on
    validation seeds, copies the best (by success, then time) and records how it chose."""
    from examples import select

    spec = RunSpec(
        agent="dqn",
        seed=1,
        env_kwargs=EASY,
        overrides=TINY,
        eval_every=10**9,
        eval_episodes=1,
        eval_alphas=(1.0,),
    )
    run = tmp_path / "run"
    train(spec, 600, run, progress=False, baselines=False, checkpoint_every=10**9, snapshot_every=300)
    # final/ is the step-600 snapshot: not evaluated twice
    assert [p.name for p in select.candidates(run)] == ["step-300", "step-600"]
    assert load_checkpoint(run / "snapshots" / "step-300").meta["step"] == 300
    out = tmp_path / "chosen"
    env = json.dumps({k: v for k, v in EASY.items() if k != "scenario"})
    with pytest.raises(SystemExit):
        select.main(["--agent", "dqn", "--run", str(run), "--out", str(out), "--seed", "0"])
    assert (
        select.main(
            [
                "--agent",
                "dqn",
                "--run",
                str(run),
                "--out",
                str(out),
                "--episodes",
                "4",
                "--workers",
                "1",
                "--env",
                env,
                "--no-progress",
            ]
        )
        == 0
    )
    sel = json.loads((out / "selection.json").read_text())
    scores = [select._rank(c) for c in sel["candidates"]]
    assert scores[sel["chosen"]] == max(scores)
    assert "Infinity" not in (out / "selection.json").read_text()  # plain JSON
    assert sel["seed"] == select.VALIDATION_SEED and sel["revision"]
    chosen = Path(sel["candidates"][sel["chosen"]]["candidate"])
    assert load_checkpoint(out).model.keys() == load_checkpoint(chosen).model.keys()
    assert (out / "model.pt").read_bytes() == (chosen / "model.pt").read_bytes()


def test_selection_reuses_training_evaluations_only_where_they_equal_a_fresh_one(tmp_path):
    """``--reuse-training-eval``: the rows of eval.csv at a snapshot's step are that snapshot's
    validation figures (training evaluates, then snapshots, with no update between): the table
    equals the one select evaluates afresh; a different spec (another seed) is evaluated."""
    from examples import select

    env = {k: v for k, v in EASY.items() if k != "scenario"}
    spec = RunSpec(
        agent="iqn",
        seed=2,
        env_kwargs=EASY,
        overrides=TINY,
        eval_every=300,
        eval_episodes=2,
        eval_alphas=(0.5, 1.0),
        eval_env_kwargs=env,
    )
    run = tmp_path / "run"
    train(spec, 600, run, progress=False, baselines=False, checkpoint_every=10**9, snapshot_every=300)
    kw = dict(episodes=2, seed=select.VALIDATION_SEED, alphas=(0.5, 1.0), workers=1, progress=False, env=env)
    fresh = select.select("iqn", [run], **kw)
    reused = select.select("iqn", [run], reuse_training_eval=True, **kw)
    assert [c["source"] for c in fresh["candidates"]] == ["evaluated"] * 2
    assert [c["source"] for c in reused["candidates"]] == ["training eval.csv"] * 2
    for a, b in zip(fresh["candidates"], reused["candidates"], strict=True):
        assert a["step"] == b["step"] and a["score_success"] == b["score_success"]
        for x, y in zip(a["per_alpha"], b["per_alpha"], strict=True):
            assert x["success_rate"] == y["success_rate"] and x["timeouts"] == y["timeouts"]
            assert x["unverified_steps"] == y["unverified_steps"]
            for k in ("crossing_time", "j_interference", "mean_abs_jerk"):
                assert (x[k] is None) == (y[k] is None), k
                assert x[k] is None or x[k] == pytest.approx(y[k], rel=1e-5, abs=1e-6), k
    assert reused["chosen"] == fresh["chosen"]
    other = select.select("iqn", [run], reuse_training_eval=True, **{**kw, "seed": 101})
    assert [c["source"] for c in other["candidates"]] == ["evaluated"] * 2


def test_replay_stores_the_acting_mask_of_the_next_state(tmp_path):
    """Every stored transition carries A_PSA(s') (what the TD target maximises over) and the
    policy mask in its observations: replaying the run's first episodes in a fresh env (the
    simulator is deterministic given seed and actions) reproduces both."""
    env_kwargs = {**EASY, "p_new": 0.4, "occluder_p_near": 1.0, "time_limit": 12.0}  # masks vary
    spec = RunSpec(
        agent="dqn", seed=5, env_kwargs=env_kwargs, overrides=SHORT, eval_every=10**9, eval_episodes=1
    )
    train(spec, 120, tmp_path, progress=False, baselines=False, checkpoint_every=120)
    replay = load_checkpoint(tmp_path / "checkpoint", with_resume=True).replay["arrays"]
    env = make_env(spec.env_id, env_kwargs, mode="train", lam=1.0)
    i, episode, partial = 0, 0, 0
    while i < len(replay["actions"]):
        obs, _ = env.reset(seed=training_seed(spec.seed, episode))
        while i < len(replay["actions"]):
            np.testing.assert_array_equal(replay["obs.policy_mask"][i], obs["policy_mask"])
            obs, _, term, trunc, info = env.step(int(replay["actions"][i]))
            assert bool(replay["ends"][i]) == (term or trunc)
            if not (term or trunc):
                np.testing.assert_array_equal(replay["next_masks"][i], env.action_masks())
                partial += bool(not env.action_masks().all())
            i += 1
            if term or trunc:
                break
        episode += 1
    assert episode >= 2 and partial > 0, "the test needs several episodes and masks that are not all True"
