"""The evaluation report of the paper's section VI-B: Table I, the figures, the shape criteria.

    python -m examples.report [--checkpoints checkpoints] [--out report] [--quick]

Reads ``CHECKPOINTS/iqn`` and ``CHECKPOINTS/dqn`` (checkpoint directories of
``examples/agents/checkpoint.py``, or ``examples.train`` output directories holding ``final/``);
a missing or unusable checkpoint is reported and its agent is left out (the rule-based policy is
always evaluated). Everything runs through :func:`examples.evaluate.run_many` (one process pool
for all episodes; identical runs are evaluated once and shared between the table and figures).

Evaluations (``budget.episodes`` seeded scenarios per configuration, the same scenarios for
every policy):

* Table I: IQN at every ``alpha`` of ``budget.alphas`` (best alpha per metric: *speed* = lowest
  crossing time, *comfort* = lowest J_interference), DQN, rule-based, on
  (sigma_d, p_coop) = (0, 0.3), (2, 0.3), (2, 0.7) and the random-configuration set;
* ``all_eval.png``: crossing time, mean |jerk| (95% CI) vs alpha, jerk distributions (random set);
* ``alpha_noise_cost.png``: J_interference vs sigma_d in 0..5 (p_coop = 0.3, so sigma_d = 0 and 2
  are Table I's first two configurations) for IQN at ``budget.noise_alphas``, DQN, rule-based;
* ``time_jerk.png``: rule-based crossing time and mean |jerk| vs emergency jerk limit 1..7
  (random set);
* ``scenarios_nice.png``: IQN return distributions of the three actions in one situation with a
  cooperative and with a non-cooperative driver (IQN only);
* ``episode.gif``: one rendered benchmark episode.

Outputs in ``OUT``: ``REPORT.md``, ``results.json``, the PNGs and the GIF. The table is printed.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from examples.evaluate import EvalSpec, checkpoint_info, default_workers, episode_seed, run_many, to_json

ALPHAS = tuple(round(0.1 * k, 1) for k in range(1, 11))
TABLE_CONFIGS: tuple[tuple[str, float | None, float | None], ...] = (
    ("sigma_d=0, p_coop=0.3", 0.0, 0.3),
    ("sigma_d=2, p_coop=0.3", 2.0, 0.3),
    ("sigma_d=2, p_coop=0.7", 2.0, 0.7),
    ("random set", None, None),
)
# Table I of the paper: (time [s], J_interference) per configuration (the first three).
PAPER_TABLE = {
    "IQN speed": ((9.80, 25.03), (8.80, 43.09), (9.94, 33.25)),
    "IQN comfort": ((11.73, 10.00), (11.08, 25.50), (12.16, 18.83)),
    "DQN": ((20.00, 10.79), (21.40, 14.17), (21.25, 20.10)),
    "Rule-based": ((7.69, 83.59), (7.75, 92.29), (7.74, 103.05)),
}
# Figure time_jerk of the paper: j_emg -> (crossing time [s], mean |jerk| [m/s^3]).
PAPER_TIME_JERK = {
    1: (15.1, 0.62),
    2: (14.2, 0.88),
    3: (11.3, 1.18),
    4: (10.0, 1.55),
    5: (9.1, 1.78),
    6: (9.3, 1.85),
    7: (8.4, 1.92),
}


@dataclass(frozen=True)
class Budget:
    """What the report evaluates (the full run is the paper's protocol)."""

    episodes: int = 30
    seed: int = 0
    alphas: tuple[float, ...] = ALPHAS
    configs: tuple[tuple[str, float | None, float | None], ...] = TABLE_CONFIGS
    noise_levels: tuple[float, ...] = (0.0, 1.0, 2.0, 3.0, 4.0, 5.0)
    noise_alphas: tuple[float, ...] = (0.1, 0.5, 1.0)
    noise_p_coop: float = 0.3
    jerk_limits: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0)
    j_emg: float = 5.0
    gif_every: int = 2
    gif_max_steps: int = 140
    nice_seeds: int = 20
    env: dict[str, Any] = field(default_factory=dict)
    label: str = "full"


FULL = Budget()
QUICK = Budget(
    episodes=6,
    alphas=(0.1, 0.5, 1.0),
    noise_levels=(0.0, 2.0, 4.0),
    noise_alphas=(0.1, 1.0),
    jerk_limits=(1.0, 3.0, 5.0, 7.0),
    gif_every=3,
    gif_max_steps=90,
    nice_seeds=6,
    label="quick",
)


def tiny(budget: Budget) -> Budget:
    """A much smaller budget for tests (``SHIELD_REPORT_TINY=1``): same code path, short episodes."""
    return dataclasses.replace(
        budget,
        episodes=2,
        alphas=(0.5, 1.0),
        configs=(TABLE_CONFIGS[0], TABLE_CONFIGS[3]),
        noise_levels=(0.0, 2.0),
        noise_alphas=(0.5,),
        jerk_limits=(3.0, 5.0),
        gif_every=4,
        gif_max_steps=12,
        nice_seeds=2,
        env={"time_limit": 4.5},
        label=budget.label + " (tiny test budget)",
    )


# ---- evaluation plan -------------------------------------------------------------------------
@dataclass
class Plan:
    budget: Budget
    ckpt: dict[str, str]  # usable agent -> checkpoint dir
    specs: list[EvalSpec] = field(default_factory=list)

    def spec(
        self,
        policy: str,
        sigma_d: float | None,
        p_coop: float | None,
        *,
        alpha: float = 1.0,
        j_emg: float | None = None,
    ) -> EvalSpec:
        b = self.budget
        s = EvalSpec(
            policy=policy,
            episodes=b.episodes,
            seed=b.seed,
            checkpoint=self.ckpt.get(policy),
            alpha=alpha if policy == "iqn" else 1.0,
            j_emg=b.j_emg if j_emg is None else j_emg,
            sigma_d=sigma_d,
            p_coop=p_coop,
            env=b.env,
        )
        if s not in self.specs:
            self.specs.append(s)
        return s

    def policies(self, alphas: tuple[float, ...]) -> list[tuple[str, float]]:
        out = [("iqn", a) for a in alphas] if "iqn" in self.ckpt else []
        if "dqn" in self.ckpt:
            out.append(("dqn", 1.0))
        return out + [("rule", 1.0)]


def build_plan(budget: Budget, ckpt: dict[str, str]) -> tuple[Plan, dict[str, Any]]:
    plan = Plan(budget, ckpt)
    layout: dict[str, Any] = {"table": {}, "noise": {}, "jerk": {}}
    for name, sd, pc in budget.configs:
        layout["table"][name] = {
            (pol, a): plan.spec(pol, sd, pc, alpha=a) for pol, a in plan.policies(budget.alphas)
        }
    for sd in budget.noise_levels:
        layout["noise"][sd] = {
            (pol, a): plan.spec(pol, sd, budget.noise_p_coop, alpha=a)
            for pol, a in plan.policies(budget.noise_alphas)
        }
    for j in budget.jerk_limits:
        layout["jerk"][j] = plan.spec("rule", None, None, j_emg=j)
    return plan, layout


# ---- selection and criteria ------------------------------------------------------------------
def _time(r: dict[str, Any]) -> float:
    """Crossing time for comparisons: no episode reached the goal = infinitely slow."""
    t = r["crossing_time"]
    return math.inf if t is None else float(t)


def table_rows(res: dict[EvalSpec, dict[str, Any]], layout: dict[str, Any], plan: Plan) -> dict[str, Any]:
    """Per configuration: the four Table I rows (policy label -> summary, alpha)."""
    out: dict[str, Any] = {}
    for name, entries in layout["table"].items():
        rows: dict[str, tuple[dict[str, Any], float | None]] = {}
        iqn = [(a, res[s]) for (pol, a), s in entries.items() if pol == "iqn"]
        if iqn:
            a_speed, r_speed = min(iqn, key=lambda x: (_time(x[1]), x[1]["j_interference"]))
            a_comf, r_comf = min(iqn, key=lambda x: (x[1]["j_interference"], _time(x[1])))
            rows["IQN speed"] = (r_speed, a_speed)
            rows["IQN comfort"] = (r_comf, a_comf)
        for (pol, _a), s in entries.items():
            if pol == "dqn":
                rows["DQN"] = (res[s], None)
            elif pol == "rule":
                rows["Rule-based"] = (res[s], None)
        out[name] = rows
    return out


def _spearman(x: list[float], y: list[float]) -> float | None:
    if len(x) < 3:
        return None
    rx = np.argsort(np.argsort(x)).astype(float)
    ry = np.argsort(np.argsort(y)).astype(float)
    if rx.std() == 0 or ry.std() == 0:
        return None
    return float(np.corrcoef(rx, ry)[0, 1])


def criteria(
    res: dict[EvalSpec, dict[str, Any]], rows: dict[str, Any], layout: dict[str, Any], plan: Plan
) -> list[dict[str, str]]:
    """The paper's shape criteria: ``{"criterion", "status" (holds/fails/n/a), "detail"}``."""
    out: list[dict[str, str]] = []

    def add(name: str, status: str, detail: str) -> None:
        out.append({"criterion": name, "status": status, "detail": detail})

    def fmt_t(r: dict[str, Any]) -> str:
        return "none reached the goal" if r["crossing_time"] is None else f"{r['crossing_time']:.2f} s"

    total = sum(r["collisions"] for r in res.values())
    eps = sum(r["episodes"] for r in res.values())
    add(
        "zero collisions with modelled vehicles",
        "holds" if total == 0 else "fails",
        f"{total} collisions in {eps} evaluated episodes; follower contacts (not modelled): "
        f"{sum(r['follower_contacts'] for r in res.values())}; unverified emergency steps: "
        f"{sum(r['unverified_steps'] for r in res.values())}",
    )

    have_iqn, have_dqn = "iqn" in plan.ckpt, "dqn" in plan.ckpt
    # rule-based fastest with the largest J_interference
    if not (have_iqn or have_dqn):
        add("rule-based fastest with the largest J_interference", "n/a", "no learned policy to compare with")
    else:
        bad = []
        for name, r in rows.items():
            rb = r["Rule-based"][0]
            if rb["crossing_time"] is None:
                bad.append(f"{name}: the rule-based policy never reached the goal")
                continue
            others = [(k, v[0]) for k, v in r.items() if k != "Rule-based"]
            faster = [k for k, v in others if _time(v) < _time(rb)]
            costlier = [k for k, v in others if v["j_interference"] > rb["j_interference"]]
            if faster or costlier:
                bad.append(f"{name}: faster {faster or '-'}, larger J {costlier or '-'}")
        add(
            "rule-based fastest with the largest J_interference",
            "fails" if bad else "holds",
            "; ".join(bad) if bad else f"in all {len(rows)} configurations",
        )
    if not have_iqn:
        for name in (
            "IQN speed-alpha within 1.3x of rule-based time with >= 2x less J_interference",
            "IQN comfort-alpha >= 3.6x less J_interference than rule-based",
            "IQN faster and less comfortable as alpha grows",
        ):
            add(name, "n/a", "no IQN checkpoint")
    else:
        d1, d2, ok1, ok2 = [], [], True, True
        for name, r in rows.items():
            rb, (sp, a_sp), (cf, a_cf) = r["Rule-based"][0], r["IQN speed"], r["IQN comfort"]
            if rb["crossing_time"] is None or sp["crossing_time"] is None:
                ok1 = False
                d1.append(
                    f"{name}: {'rule-based' if rb['crossing_time'] is None else 'IQN'} never reached the goal"
                )
            ratio_t = _time(sp) / _time(rb) if math.isfinite(_time(rb)) else math.nan
            ratio_j = rb["j_interference"] / sp["j_interference"] if sp["j_interference"] > 0 else math.inf
            ok1 &= bool(ratio_t <= 1.3 and ratio_j >= 2.0)
            if math.isfinite(ratio_t):
                d1.append(f"{name}: alpha={a_sp:g} time x{ratio_t:.2f}, J /{ratio_j:.2f}")
            ratio_c = rb["j_interference"] / cf["j_interference"] if cf["j_interference"] > 0 else math.inf
            # a policy that never crosses has no interference: it must reach the goal to count
            crossed = cf["crossing_time"] is not None
            ok2 &= bool(ratio_c >= 3.6 and crossed)
            d2.append(
                f"{name}: alpha={a_cf:g} J /{ratio_c:.2f}" + ("" if crossed else " (never reached the goal)")
            )
        add(
            "IQN speed-alpha within 1.3x of rule-based time with >= 2x less J_interference",
            "holds" if ok1 else "fails",
            "; ".join(d1),
        )
        add(
            "IQN comfort-alpha >= 3.6x less J_interference than rule-based",
            "holds" if ok2 else "fails",
            "; ".join(d2),
        )
    if not have_dqn:
        add("DQN slowest", "n/a", "no DQN checkpoint")
    else:
        bad = [
            name
            for name, r in rows.items()
            if any(
                _time(v[0]) > _time(r["DQN"][0])
                or (v[0]["crossing_time"] is None and r["DQN"][0]["crossing_time"] is None)
                for k, v in r.items()
                if k != "DQN"
            )
        ]
        add(
            "DQN slowest",
            "fails" if bad else "holds",
            ("a policy as slow as (never crossing) or slower than DQN in: " + ", ".join(bad))
            if bad
            else "; ".join(f"{n}: {fmt_t(r['DQN'][0])}" for n, r in rows.items()),
        )
    if have_iqn:
        name = plan.budget.configs[-1][0]
        entries = layout["table"][name]
        alphas = [a for (pol, a) in entries if pol == "iqn"]
        rs = [res[entries[("iqn", a)]] for a in alphas]
        rho_t = _spearman(alphas, [_time(r) for r in rs])
        rho_j = _spearman(alphas, [r["mean_abs_jerk"] for r in rs])
        rho_ji = _spearman(alphas, [r["j_interference"] for r in rs])
        ok = rho_t is not None and rho_j is not None and rho_t < 0 and rho_j > 0

        def f(x: float | None) -> str:
            return "n/a" if x is None else f"{x:+.2f}"

        add(
            "IQN faster and less comfortable as alpha grows",
            "holds" if ok else ("n/a" if rho_t is None or rho_j is None else "fails"),
            f"{name}: Spearman rho(alpha, crossing time) = {f(rho_t)} (want < 0), "
            f"rho(alpha, mean |jerk|) = {f(rho_j)} (want > 0); rho(alpha, J_interference) = {f(rho_ji)}",
        )
    return out


# ---- figures ---------------------------------------------------------------------------------
def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    """Lay out, write (PNG, 110 dpi) and close a figure."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def fig_all_eval(res: dict[EvalSpec, dict[str, Any]], layout: dict[str, Any], plan: Plan, path: Path) -> Path:
    plt = _plt()
    name = plan.budget.configs[-1][0]
    entries = layout["table"][name]
    alphas = sorted(a for (pol, a) in entries if pol == "iqn")
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    base = {"dqn": ("DQN", "tab:green"), "rule": ("Rule-based", "tab:red")}
    for ax, key, ci, label in (
        (axes[0], "crossing_time", "crossing_time_ci95", "avg. crossing time [s]"),
        (axes[1], "mean_abs_jerk", "mean_abs_jerk_ci95", "avg. |jerk| [m/s^3]"),
    ):
        if alphas:
            y = [res[entries[("iqn", a)]][key] for a in alphas]
            e = [res[entries[("iqn", a)]][ci] or 0.0 for a in alphas]
            y = [math.nan if v is None else v for v in y]
            ax.errorbar(alphas, y, yerr=e, marker="o", capsize=3, label="IQN (CVaR alpha)", color="tab:blue")
        for pol, (lab, col) in base.items():
            if (pol, 1.0) in entries:
                r = res[entries[(pol, 1.0)]]
                if r[key] is not None:
                    ax.axhline(r[key], color=col, ls="--", label=f"{lab}: {r[key]:.2f}")
                    if r[ci]:
                        ax.axhspan(r[key] - r[ci], r[key] + r[ci], color=col, alpha=0.1)
        ax.set_xlabel("alpha")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    axes[0].set_title(f"crossing time ({name})")
    axes[1].set_title("mean |jerk| with 95% CI")
    ax = axes[2]
    edges = np.array(next(iter(res.values()))["jerk_histogram"]["edges"])
    centres = 0.5 * (edges[1:] + edges[:-1])
    shown = [("iqn", a) for a in alphas if a in (alphas[0], alphas[len(alphas) // 2], alphas[-1])]
    cmap = plt.get_cmap("Blues")
    for k, key in enumerate(shown + [p for p in (("dqn", 1.0), ("rule", 1.0)) if p in entries]):
        r = res[entries[key]]
        counts = np.array(r["jerk_histogram"]["counts"], dtype=float)
        dens = counts / max(1.0, counts.sum())
        if key[0] == "iqn":
            lab, col = f"IQN alpha={key[1]:g}", cmap(0.45 + 0.5 * k / max(1, len(shown)))
        else:
            lab, col = base[key[0]]
        ax.step(centres, dens, where="mid", label=lab, color=col)
    ax.axvspan(-1.5, 1.5, color="tab:green", alpha=0.12, label="RL jerk range")
    ax.set_yscale("log")
    ax.set_xlabel("executed jerk [m/s^3]")
    ax.set_ylabel("fraction of steps")
    ax.set_title("jerk distribution")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def fig_noise(res: dict[EvalSpec, dict[str, Any]], layout: dict[str, Any], path: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    levels = sorted(layout["noise"])
    keys = list(next(iter(layout["noise"].values())))
    for key in keys:
        y = [res[layout["noise"][sd][key]]["j_interference"] for sd in levels]
        pol, a = key
        lab = {"iqn": f"IQN alpha={a:g}", "dqn": "DQN", "rule": "Rule-based"}[pol]
        style = {"dqn": dict(color="tab:green", ls="--"), "rule": dict(color="tab:red", ls="--")}.get(pol, {})
        ax.plot(levels, y, marker="o", label=lab, **style)
    ax.set_xlabel("perception noise sigma_d [m] (sigma_v = 2 sigma_d)")
    ax.set_ylabel("J_interference")
    ax.set_title("safety interference cost vs noise")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def fig_time_jerk(res: dict[EvalSpec, dict[str, Any]], layout: dict[str, Any], path: Path) -> Path:
    plt = _plt()
    js = sorted(layout["jerk"])
    rs = [res[layout["jerk"][j]] for j in js]
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    t = [math.nan if r["crossing_time"] is None else r["crossing_time"] for r in rs]
    ax.plot(js, t, marker="o", color="tab:blue", label="avg. crossing time")
    pj = sorted(PAPER_TIME_JERK)
    ax.plot(pj, [PAPER_TIME_JERK[j][0] for j in pj], ls=":", color="tab:blue", alpha=0.6, label="paper: time")
    ax.set_xlabel("emergency jerk limit j_emg [m/s^3]")
    ax.set_ylabel("avg. crossing time [s]")
    ax2 = ax.twinx()
    ax2.plot(js, [r["mean_abs_jerk"] for r in rs], marker="+", color="tab:red", label="avg. |jerk|")
    ax2.plot(
        pj, [PAPER_TIME_JERK[j][1] for j in pj], ls=":", color="tab:red", alpha=0.6, label="paper: |jerk|"
    )
    ax2.set_ylabel("avg. |jerk| [m/s^3]")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=8, loc="upper center")
    ax.grid(alpha=0.3)
    ax.set_title("rule-based policy vs emergency jerk limit")
    return _save(fig, path)


def _quantiles(agent: Any, obs: dict[str, Any], n: int = 200) -> np.ndarray:
    """(n, n_actions) quantile values at the midpoints of n equal tau bins."""
    import torch

    from examples.agents.encoder import obs_to_torch

    taus = ((torch.arange(n, dtype=torch.float32) + 0.5) / n)[None, :]
    with torch.no_grad():
        return agent.online(obs_to_torch(obs), taus)[0].numpy()


def fig_scenarios_nice(agent: Any, alpha: float, budget: Budget, path: Path) -> dict[str, Any]:
    """Find a crossing situation where a cooperative driver yields; rebuild it with the same driver
    non-cooperative (same seed and ego jerks, ``p_coop`` 1 vs 0) and draw the IQN return
    distributions of the three actions in both."""
    import gymnasium as gym

    import examples.sim  # noqa: F401
    from examples.evaluate import ENV_ID
    from examples.sim.rendering import render_frame

    plt = _plt()
    kw = {**budget.env, "scenario": "crossing", "sigma_d": 1.0, "p_new": 0.4}
    found = None
    for k in range(budget.nice_seeds):
        seed = episode_seed(budget.seed + 7919, k)
        env = gym.make(ENV_ID, p_coop=1.0, **kw).unwrapped
        obs, info = env.reset(seed=seed)
        jerks: list[float] = []
        run = 0
        for _ in range(int(env.params.time_limit / env.params.dt)):
            mask = info["safe_actions"]
            i = agent.greedy(obs, alpha)
            if not mask[i]:
                import shield

                j = float(shield.emergency_action(info["scene"], env.shield_config).jerk)
            else:
                j = float(env.actions[i])
            obs, _, term, trunc, info = env.step(j)
            jerks.append(j)
            if term or trunc:
                break
            snap = env.snapshot()
            yielding = any(v["yielding"] and v["tracked"] for v in snap["vehicles"])
            run = run + 1 if yielding else 0
            if run >= 3:  # the history shows the driver slowing down
                found = (seed, list(jerks), obs, snap)
                break
        if found:
            break
    note = ""
    if found is None:
        note = "no yielding driver found in the searched seeds; showing step 8 of the first seed"
        seed = episode_seed(budget.seed + 7919, 0)
        env = gym.make(ENV_ID, p_coop=1.0, **kw).unwrapped
        obs, info = env.reset(seed=seed)
        jerks = []
        for _ in range(8):
            obs, _, term, trunc, info = env.step(0.0)
            jerks.append(0.0)
            if term or trunc:
                break
        found = (seed, jerks, obs, env.snapshot())
    seed, jerks, obs_coop, snap = found
    env_nc = gym.make(ENV_ID, p_coop=0.0, **kw).unwrapped
    obs_nc, _ = env_nc.reset(seed=seed)
    for j in jerks:
        obs_nc, _, term, trunc, _ = env_nc.step(j)
        if term or trunc:
            note += " (the non-cooperative replay ended early)"
            break
    names = [f"a={a:+.1f}" for a in env_nc.actions]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), gridspec_kw={"width_ratios": [1.3, 1, 1]})
    axes[0].imshow(render_frame(snap))
    axes[0].axis("off")
    axes[0].set_title(f"situation (cooperative variant), seed {seed}, t={snap['time']:.1f}s", fontsize=9)
    out: dict[str, Any] = {"seed": seed, "steps": len(jerks), "alpha": alpha, "note": note.strip()}
    colors = ("tab:blue", "tab:orange", "tab:green")
    for ax, (title, obs) in zip(
        axes[1:], (("non-cooperative driver", obs_nc), ("cooperative driver", obs_coop)), strict=True
    ):
        q = _quantiles(agent, obs)
        k = max(1, int(round(alpha * q.shape[0])))
        cvar = np.sort(q, axis=0)[:k].mean(axis=0)
        best = int(np.argmax(cvar))
        lo, hi = float(q.min()), float(q.max())
        pad = 0.1 * (hi - lo + 1e-3)
        grid = np.linspace(lo - pad, hi + pad, 300)
        for a in range(q.shape[1]):
            bw = max(1e-3, 1.06 * q[:, a].std() * q.shape[0] ** -0.2)
            dens = np.exp(-0.5 * ((grid[:, None] - q[None, :, a]) / bw) ** 2).sum(axis=1)
            dens /= dens.sum() * (grid[1] - grid[0])
            ax.plot(grid, dens, color=colors[a], label=f"{names[a]}: CVaR_{alpha:g}={cvar[a]:.3f}")
            if a == best:
                ax.fill_between(grid, dens, color=colors[a], alpha=0.3)
        ax.set_title(title)
        ax.set_xlabel("return Z")
        ax.set_ylabel("density")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        out[title] = {"cvar": cvar.tolist(), "chosen": names[best], "mean": q.mean(axis=0).tolist()}
    _save(fig, path)
    return out


def record_gif(
    budget: Budget, policy: str, checkpoint: str | None, alpha: float, path: Path
) -> dict[str, Any]:
    from examples.evaluate import Runner, make_policy
    from examples.sim.rendering import record_episode

    spec = EvalSpec(
        policy=policy,
        episodes=1,
        seed=budget.seed,
        checkpoint=checkpoint,
        alpha=alpha,
        j_emg=budget.j_emg,
        env=budget.env,
    )
    runner = Runner()
    env = runner.env(spec, "crossing")
    pol = make_policy(policy, runner.agent(policy, checkpoint), alpha)
    _, info = record_episode(
        env,
        lambda obs, info: pol(obs, env.get_wrapper_attr("action_masks")()),
        path,
        seed=episode_seed(budget.seed, 0),
        max_steps=budget.gif_max_steps,
        every=budget.gif_every,
    )
    return {"policy": policy, "alpha": alpha, "goal": bool(info.get("goal")), "time": float(info["time"])}


# ---- the report ------------------------------------------------------------------------------
def _f(x: Any, nd: int = 2) -> str:
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{nd}f}"


def table_markdown(rows: dict[str, Any], budget: Budget) -> str:
    names = list(rows)
    paper_idx = {c[0]: i for i, c in enumerate(TABLE_CONFIGS[:3])}
    head = "| Policy | alpha | " + " | ".join(f"{n}: time [s] | {n}: J_int" for n in names) + " |"
    sep = "|" + "---|" * (2 + 2 * len(names))
    lines = [head, sep]
    labels = ("IQN speed", "IQN comfort", "DQN", "Rule-based")
    for lab in labels:
        cells = [lab]
        alphas = {rows[n][lab][1] for n in names if lab in rows[n]}
        cells.append(", ".join(f"{a:g}" for a in sorted(alphas)) if alphas and None not in alphas else "—")
        for n in names:
            paper = PAPER_TABLE[lab][paper_idx[n]] if n in paper_idx else None
            if lab not in rows[n]:
                cells += [
                    "not evaluated" + (f" (paper {paper[0]:.2f})" if paper else ""),
                    "not evaluated" + (f" (paper {paper[1]:.2f})" if paper else ""),
                ]
                continue
            r, a = rows[n][lab]
            t = _f(r["crossing_time"])
            j = _f(r["j_interference"])
            if lab.startswith("IQN") and len(alphas) > 1:
                t = f"{t} (a={a:g})"
            t = f"{t} [{r['success_rate']:.0%}]"  # the time is over the episodes that reached the goal
            cells += [
                t + (f" (paper {paper[0]:.2f})" if paper else ""),
                j + (f" (paper {paper[1]:.2f})" if paper else ""),
            ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def table_text(rows: dict[str, Any]) -> str:
    lines = []
    for n, r in rows.items():
        lines.append(f"== {n}")
        lines.append(
            f"   {'policy':<12} {'alpha':>5} {'time[s]':>8} {'J_int':>8} {'|jerk|':>7} {'success':>7}"
        )
        for lab, (s, a) in r.items():
            lines.append(
                f"   {lab:<12} {'' if a is None else f'{a:g}':>5} {_f(s['crossing_time']):>8} "
                f"{_f(s['j_interference']):>8} {_f(s['mean_abs_jerk']):>7} {s['success_rate']:>7.2f}"
            )
    return "\n".join(lines)


def all_results_markdown(res: dict[EvalSpec, dict[str, Any]]) -> str:
    lines = [
        "| policy | alpha | j_emg | sigma_d | p_coop | episodes | success | time [s] | J_int | mean abs jerk "
        "| timeouts | collisions | follower contacts | unverified |",
        "|" + "---|" * 14,
    ]
    for s, r in res.items():
        lines.append(
            f"| {s.policy} | {s.alpha:g} | {s.j_emg:g} | {'random' if s.sigma_d is None else f'{s.sigma_d:g}'} | "  # noqa: E501
            f"{'random' if s.p_coop is None else f'{s.p_coop:g}'} | {r['episodes']} | {r['success_rate']:.2f} | "  # noqa: E501
            f"{_f(r['crossing_time'])} | {_f(r['j_interference'])} | {_f(r['mean_abs_jerk'])} ± "
            f"{_f(r['mean_abs_jerk_ci95'])} | {r['timeouts']} | {r['collisions']} | {r['follower_contacts']} | "  # noqa: E501
            f"{r['unverified_steps']} |"
        )
    return "\n".join(lines)


def make_report(
    checkpoints: str | Path = "checkpoints",
    out: str | Path = "report",
    *,
    budget: Budget = FULL,
    workers: int | None = None,
    progress: bool = True,
    preface: str = "",
) -> dict[str, Any]:
    import torch

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    checkpoints = Path(checkpoints)
    ckpt: dict[str, str] = {}
    ckpt_notes: dict[str, str] = {}
    for agent in ("iqn", "dqn"):
        d = checkpoints / agent
        if not d.exists():
            ckpt_notes[agent] = f"`{d}` is missing: {agent.upper()} not evaluated"
            continue
        ok, msg = checkpoint_info(agent, d)
        if ok:
            ckpt[agent] = str(d)
            ckpt_notes[agent] = f"`{d}`: {msg}"
        else:
            ckpt_notes[agent] = f"`{d}` is unusable ({msg}): {agent.upper()} not evaluated"
    plan, layout = build_plan(budget, ckpt)
    workers = default_workers() if workers is None else workers
    summaries = run_many(plan.specs, workers=workers, progress=progress, desc=f"report ({budget.label})")
    res = dict(zip(plan.specs, summaries, strict=True))
    t_eval = time.perf_counter() - t0
    rows = table_rows(res, layout, plan)
    crit = criteria(res, rows, layout, plan)

    figs: dict[str, str] = {}
    notes: dict[str, str] = {}
    figs["all_eval"] = fig_all_eval(res, layout, plan, out / "all_eval.png").name
    figs["alpha_noise_cost"] = fig_noise(res, layout, out / "alpha_noise_cost.png").name
    figs["time_jerk"] = fig_time_jerk(res, layout, out / "time_jerk.png").name
    rand_name = budget.configs[-1][0]
    comfort_alpha = rows[rand_name]["IQN comfort"][1] if "iqn" in ckpt else None
    nice = None
    if "iqn" in ckpt:
        from examples.evaluate import load_agent

        agent = load_agent("iqn", ckpt["iqn"])
        nice = fig_scenarios_nice(agent, float(comfort_alpha), budget, out / "scenarios_nice.png")
        figs["scenarios_nice"] = "scenarios_nice.png"
    else:
        notes["scenarios_nice"] = "skipped: needs the IQN checkpoint (learned return distributions)"
    gif_policy = ("iqn", ckpt.get("iqn"), float(comfort_alpha)) if "iqn" in ckpt else ("rule", None, 1.0)
    gif = record_gif(budget, *gif_policy, out / "episode.gif")
    wall = time.perf_counter() - t0

    results = {
        "budget": dataclasses.asdict(budget),
        "checkpoints": ckpt_notes,
        "workers": workers,
        "wall_s": wall,
        "evaluation_wall_s": t_eval,
        "main_process_cpu_s": time.process_time() - cpu0,
        "criteria": crit,
        "table": {
            n: {
                lab: {
                    "alpha": a,
                    **{k: s[k] for k in ("crossing_time", "j_interference", "mean_abs_jerk", "success_rate")},
                }
                for lab, (s, a) in r.items()
            }
            for n, r in rows.items()
        },
        "scenarios_nice": nice,
        "gif": gif,
        "evaluations": [
            {k: v for k, v in r.items() if k != "records"}
            | {"records": [{k: v for k, v in e.items() if k != "jerk_hist"} for e in r["records"]]}
            for r in summaries
        ],
    }
    to_json(results, out / "results.json")

    quick = budget.label != "full"
    md = [f"# Evaluation report (paper section VI-B){' — QUICK RUN' if quick else ''}", ""]
    if quick:
        md += [
            f"> **{budget.label.upper()} RUN**: {budget.episodes} episodes per configuration, alphas "
            f"{', '.join(f'{a:g}' for a in budget.alphas)}, noise levels "
            f"{', '.join(f'{x:g}' for x in budget.noise_levels)}, jerk limits "
            f"{', '.join(f'{x:g}' for x in budget.jerk_limits)}"
            + (f", env overrides {budget.env}" if budget.env else "")
            + ". Numbers are indicative only; run `make demo` (without QUICK) for the full protocol.",
            "",
        ]
    md += [preface, ""] if preface else []
    md += [
        "## Setup",
        "",
        f"* Benchmark: {budget.episodes} seeded scenarios per configuration (seed {budget.seed}; episode i: "
        "crossing for even i, merging for odd i; traffic p_new and desired speeds, geometry, occluders and start "  # noqa: E501
        "state drawn from the episode seed; the same scenarios for every policy). sigma_v = 2 sigma_d. "
        "Random-configuration set: sigma_d in {0, 1, 2} m, p_coop in {0.1, 0.4, 0.7} drawn per episode.",
        f'* Policies act behind `ShieldWrapper(mode="eval")`; emergency jerk limit j_emg = {budget.j_emg:g} m/s^3 '  # noqa: E501
        "(except in the jerk-limit sweep). IQN acts greedily on CVaR_alpha (midpoint taus), DQN on Q, the rule-based "  # noqa: E501
        "policy takes the fastest PSA action.",
        "* Time = mean crossing time of the episodes that reached the goal (— if none did); "
        "J_int = sum of a_emg^2 / episodes; mean |jerk| over all executed steps (95% CI over episodes).",
        *[f"* {a.upper()} checkpoint: {m}" for a, m in ckpt_notes.items()],
        f"* Run: {len(plan.specs)} distinct evaluations, {sum(s.episodes for s in plan.specs)} episodes, "
        f"{workers} worker processes, {wall:.0f} s wall ({t_eval:.0f} s evaluation), "
        f"{platform.python_version()} on {os.cpu_count()} cores.",
        "",
    ]
    md += [
        "## Table I",
        "",
        "Best alpha per metric chosen among the evaluated alphas (speed: lowest time; comfort: "
        "lowest J_int). Paper values in parentheses. [x%]: the share of the episodes that reached the "
        "goal within the time limit (the time is the mean over those only; the paper reports no "
        "failures).",
        "",
        table_markdown(rows, budget),
        "",
    ]
    md += ["## Shape criteria of the paper", "", "| criterion | status | detail |", "|---|---|---|"]
    md += [f"| {c['criterion']} | **{c['status']}** | {c['detail']} |" for c in crit]
    md += ["", "## Figures", ""]
    captions = {
        "all_eval": "Random-configuration set. Left: crossing time vs alpha; middle: mean |jerk| (95% CI) vs alpha; "  # noqa: E501
        "right: executed jerk distribution (green band: RL jerk range; outside: emergency interference).",
        "alpha_noise_cost": f"J_interference vs sigma_d (p_coop = {budget.noise_p_coop:g}).",
        "time_jerk": "Rule-based policy vs emergency jerk limit (random-configuration set); dotted: paper.",
        "scenarios_nice": "IQN return distributions (filled: the action with the highest CVaR) in one situation with a "  # noqa: E501
        "cooperative (yielding) and a non-cooperative driver (same seed and ego jerks).",
    }
    for key in ("all_eval", "alpha_noise_cost", "time_jerk", "scenarios_nice"):
        md.append(f"### {key}")
        md.append("")
        if key in figs:
            md += [f"![{key}]({figs[key]})", "", captions[key]]
            if key == "scenarios_nice" and nice:
                md.append("")
                md.append(
                    f"Seed {nice['seed']}, after {nice['steps']} steps, alpha = {nice['alpha']:g}: chosen action "  # noqa: E501
                    f"non-cooperative {nice['non-cooperative driver']['chosen']}, cooperative "
                    f"{nice['cooperative driver']['chosen']}. {nice['note']}"
                )
        else:
            md.append(f"*{notes[key]}*")
        md.append("")
    md += [
        "### Rendered episode",
        "",
        "![episode](episode.gif)",
        "",
        f"Benchmark episode 0 (crossing), policy {gif['policy']}"
        + (f" alpha={gif['alpha']:g}" if gif["policy"] == "iqn" else "")
        + f": {'reached the goal' if gif['goal'] else 'did not reach the goal'} at t = {gif['time']:.1f} s"
        + ("" if gif["goal"] else " (recording capped)")
        + ".",
        "",
    ]
    md += ["## All evaluations", "", all_results_markdown(res), ""]
    (out / "REPORT.md").write_text("\n".join(md))
    print(table_text(rows))
    print()
    for c in crit:
        print(f"[{c['status']:>5}] {c['criterion']}: {c['detail']}")
    print(f"\nreport: {out / 'REPORT.md'}  ({wall:.0f} s)")
    return results


def budget_from_env(budget: Budget) -> Budget:
    if os.environ.get("SHIELD_REPORT_TINY"):
        budget = tiny(budget)
    return budget


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m examples.report", description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoints", type=Path, default=Path("checkpoints"))
    p.add_argument("--out", type=Path, default=Path("report"))
    p.add_argument("--quick", action="store_true", help="a small budget (labelled QUICK in the report)")
    p.add_argument("--episodes", type=int, default=None, help="override the episodes per configuration")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    budget = budget_from_env(QUICK if args.quick else FULL)
    if args.episodes is not None:
        budget = dataclasses.replace(
            budget,
            episodes=args.episodes,
            label=budget.label
            if budget.label != "full" or args.episodes == 30
            else f"custom ({args.episodes} episodes)",
        )
    if args.seed is not None:
        budget = dataclasses.replace(budget, seed=args.seed)
    make_report(
        args.checkpoints, args.out, budget=budget, workers=args.workers, progress=not args.no_progress
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
