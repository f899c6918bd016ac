"""The evaluation report of the paper's section VI-B: Table I, the figures, the shape criteria.

    python -m examples.report [--checkpoints checkpoints] [--out report] [--quick]

Reads ``CHECKPOINTS/iqn`` and ``CHECKPOINTS/dqn`` (checkpoint directories of
``examples/agents/checkpoint.py``, or ``examples.train`` output directories holding ``final/``);
a missing or unusable checkpoint is reported and its agent is left out (the rule-based policy is
always evaluated). Everything runs through :func:`examples.evaluate.run_many` (one process pool
for all episodes; identical runs are evaluated once and shared between the table and figures).

Evaluations (``budget.episodes`` seeded scenarios per configuration, the same scenarios for
every policy):

* Table I: IQN at every ``alpha`` of ``budget.alphas`` (best alpha per metric among those that
  reach the goal in >= 95 % of the episodes: *speed* = lowest crossing time, *comfort* = lowest
  J_interference), DQN, rule-based, on (sigma_d, p_coop) = (0, 0.3), (2, 0.3), (2, 0.7) and the
  random-configuration set, with the success share beside every time, the seven criteria of
  issue 12 (each holds / fails / n/a with its numbers) and the unverified steps per configuration;
* ``all_eval.png``: crossing time, mean |jerk| (95% CI) vs alpha, jerk distributions (random set);
* ``alpha_noise_cost.png``: J_interference vs sigma_d in 0..5 (p_coop = 0.3, so sigma_d = 0 and 2
  are Table I's first two configurations) for IQN at ``budget.noise_alphas``, DQN, rule-based;
* ``time_jerk.png``: rule-based crossing time and mean |jerk| vs emergency jerk limit 1..7
  (random set);
* ``scenarios_nice.png``: IQN return distributions of the three actions in one situation with a
  cooperative and with a non-cooperative driver (IQN only);
* ``episode.gif``: one rendered benchmark episode.

Outputs in ``OUT``: ``results.json`` (every evaluation with its spec and episode records, the
layout, and the parts derived from them: Table I rows, criteria, unverified steps), and
``REPORT.md`` with the PNGs rendered from it alone, plus the two figures that need the live agent
and simulator (``scenarios_nice.png``, ``episode.gif``). ``--render-only`` rebuilds ``REPORT.md``,
the three summary figures and the derived parts from ``results.json`` without evaluating. The
table and the criteria are printed.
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

from examples.agents.checkpoint import git_revision
from examples.evaluate import (
    BENCHMARK_SEED,
    EvalSpec,
    checkpoint_info,
    default_workers,
    episode_seed,
    run_many,
    to_json,
)

RESULTS_FORMAT = "shield-report/2"

ALPHAS = tuple(round(0.1 * k, 1) for k in range(1, 11))
TABLE_CONFIGS: tuple[tuple[str, float | None, float | None], ...] = (
    ("sigma_d=0, p_coop=0.3", 0.0, 0.3),
    ("sigma_d=2, p_coop=0.3", 2.0, 0.3),
    ("sigma_d=2, p_coop=0.7", 2.0, 0.7),
    ("sigma_d=1, p_coop=0.3", 1.0, 0.3),  # not in the paper's table: the training noise level
    ("random set", None, None),  # last (the figures and criterion 6 read it there)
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
    seed: int = BENCHMARK_SEED
    alphas: tuple[float, ...] = ALPHAS
    configs: tuple[tuple[str, float | None, float | None], ...] = TABLE_CONFIGS
    noise_levels: tuple[float, ...] = (0.0, 1.0, 2.0, 3.0, 4.0, 5.0)
    noise_alphas: tuple[float, ...] = (0.1, 0.5, 1.0)
    noise_p_coop: float = 0.3
    jerk_limits: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0)
    # issue 11: the rule-based policy with the tracker (the default) against raw perception
    # (``tracker=False``), p_coop = noise_p_coop
    tracking_levels: tuple[float, ...] = (0.0, 1.0, 2.0)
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
        configs=(TABLE_CONFIGS[0], TABLE_CONFIGS[-1]),
        noise_levels=(0.0, 2.0),
        noise_alphas=(0.5,),
        jerk_limits=(3.0, 5.0),
        tracking_levels=(2.0,),
        gif_every=4,
        gif_max_steps=12,
        nice_seeds=2,
        env={"time_limit": 4.5},
        label=budget.label + " (tiny test budget)",
    )


# ---- evaluation plan -------------------------------------------------------------------------
def policy_key(policy: str, alpha: float) -> str:
    """The JSON name of a policy in the layout: ``"iqn:0.3"``, ``"dqn"``, ``"rule"``."""
    return f"iqn:{alpha:g}" if policy == "iqn" else policy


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
        env: dict[str, Any] | None = None,
    ) -> int:
        """The index of the evaluation (identical ones are evaluated once); ``env``: overrides
        on top of the budget's."""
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
            env={**b.env, **(env or {})},
        )
        if s not in self.specs:
            self.specs.append(s)
        return self.specs.index(s)

    def policies(self, alphas: tuple[float, ...]) -> list[tuple[str, float]]:
        out = [("iqn", a) for a in alphas] if "iqn" in self.ckpt else []
        if "dqn" in self.ckpt:
            out.append(("dqn", 1.0))
        return out + [("rule", 1.0)]


def build_plan(budget: Budget, ckpt: dict[str, str]) -> tuple[Plan, dict[str, Any]]:
    """The evaluations and the layout (JSON-able: every entry is an index into the evaluations):
    ``table[config][policy key]``, ``noise[sigma_d][policy key]``, ``jerk[j_emg]``,
    ``tracking[sigma_d]["tracked" | "raw"]`` (rule-based)."""
    plan = Plan(budget, ckpt)
    layout: dict[str, Any] = {"table": {}, "noise": {}, "jerk": {}, "tracking": {}}
    for name, sd, pc in budget.configs:
        layout["table"][name] = {
            policy_key(pol, a): plan.spec(pol, sd, pc, alpha=a) for pol, a in plan.policies(budget.alphas)
        }
    for sd in budget.noise_levels:
        layout["noise"][f"{sd:g}"] = {
            policy_key(pol, a): plan.spec(pol, sd, budget.noise_p_coop, alpha=a)
            for pol, a in plan.policies(budget.noise_alphas)
        }
    for j in budget.jerk_limits:
        layout["jerk"][f"{j:g}"] = plan.spec("rule", None, None, j_emg=j)
    for sd in budget.tracking_levels:
        layout["tracking"][f"{sd:g}"] = {
            "tracked": plan.spec("rule", sd, budget.noise_p_coop),
            "raw": plan.spec("rule", sd, budget.noise_p_coop, env={"tracker": False}),
        }
    return plan, layout


# ---- derived results: Table I rows, criteria, unverified steps (pure functions of results) ----
LABELS = ("IQN speed", "IQN comfort", "DQN", "Rule-based")
SUCCESS_TARGET = 0.95  # issue 12: every policy reaches the goal in >= 95 % of the episodes


def _time(r: dict[str, Any]) -> float:
    """Crossing time for comparisons: no episode reached the goal = infinitely slow."""
    t = r["crossing_time"]
    return math.inf if t is None else float(t)


def iqn_alphas(entries: dict[str, int]) -> list[float]:
    return sorted(float(k.split(":")[1]) for k in entries if k.startswith("iqn:"))


def table_rows(ev: list[dict[str, Any]], layout: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Per configuration: Table I row label -> ``{"eval": index, "alpha": a or None}``.

    The IQN rows pick the best alpha per metric (paper: "selected the best policy according to
    each metric") among the alphas that reach the goal in >= 95 % of the episodes (when none
    does: among those with the highest success share), so that a policy that rarely crosses
    cannot win on a time averaged over its few easy crossings, or on the zero interference of
    standing still: speed = lowest crossing time (ties: lower J_int), comfort = lowest J_int
    (ties: lower time)."""
    out: dict[str, dict[str, Any]] = {}
    for name, entries in layout["table"].items():
        rows: dict[str, Any] = {}
        alphas = iqn_alphas(entries)
        if alphas:
            cand = [(a, entries[f"iqn:{a:g}"]) for a in alphas]
            good = [c for c in cand if ev[c[1]]["success_rate"] >= SUCCESS_TARGET]
            if not good:
                best = max(ev[i]["success_rate"] for _, i in cand)
                good = [c for c in cand if ev[c[1]]["success_rate"] == best]
            a_sp, i_sp = min(good, key=lambda c: (_time(ev[c[1]]), ev[c[1]]["j_interference"]))
            a_cf, i_cf = min(good, key=lambda c: (ev[c[1]]["j_interference"], _time(ev[c[1]])))
            rows["IQN speed"] = {"eval": i_sp, "alpha": a_sp}
            rows["IQN comfort"] = {"eval": i_cf, "alpha": a_cf}
        if "dqn" in entries:
            rows["DQN"] = {"eval": entries["dqn"], "alpha": None}
        rows["Rule-based"] = {"eval": entries["rule"], "alpha": None}
        out[name] = rows
    return out


def _ranks(x: list[float]) -> np.ndarray:
    """Ranks with ties averaged (equal values share their mean rank; inf is the largest)."""
    a = np.asarray(x, dtype=float)
    order = np.argsort(a, kind="stable")
    ranks = np.empty(len(a))
    ranks[order] = np.arange(len(a), dtype=float)
    for v in np.unique(a):
        tie = a == v
        ranks[tie] = ranks[tie].mean()
    return ranks


def _spearman(x: list[float], y: list[float]) -> float | None:
    """Spearman's rank correlation (ties averaged); ``None`` below 3 points or without spread."""
    if len(x) < 3:
        return None
    rx, ry = _ranks(x), _ranks(y)
    if rx.std() == 0 or ry.std() == 0:
        return None
    return float(np.corrcoef(rx, ry)[0, 1])


def _label(lab: str, row: dict[str, Any]) -> str:
    return lab if row["alpha"] is None else f"{lab} (a={row['alpha']:g})"


def _ft(r: dict[str, Any]) -> str:
    """A crossing time with its success share."""
    t = "never reached the goal" if r["crossing_time"] is None else f"{r['crossing_time']:.2f} s"
    return f"{t} [{r['success_rate']:.0%}]"


CRITERIA = (
    "every policy reaches the goal in >= 95 % of the episodes of every configuration",
    "zero collisions with modelled vehicles",
    "rule-based fastest with the largest J_interference",
    "DQN slowest",
    "IQN speed-alpha within 1.3x of rule-based time with >= 2x less J_interference",
    "IQN comfort-alpha >= 3.6x less J_interference than rule-based",
    "IQN faster and less comfortable as alpha grows",
)


def criteria(
    ev: list[dict[str, Any]], rows: dict[str, dict[str, Any]], layout: dict[str, Any]
) -> list[dict[str, str]]:
    """The paper's claims (issue 12's targets): ``{"criterion", "status", "detail"}`` with status
    ``holds`` / ``fails`` / ``n/a`` and the numbers that decide it."""
    out: list[dict[str, str]] = []

    def add(k: int, status: str, detail: str) -> None:
        out.append({"criterion": CRITERIA[k], "status": status, "detail": detail})

    def r(row: dict[str, Any]) -> dict[str, Any]:
        return ev[row["eval"]]

    have = {lab for rs in rows.values() for lab in rs}
    have_iqn, have_dqn = "IQN speed" in have, "DQN" in have

    # 0. success >= 95 % for every Table I row in every configuration
    low = [
        f"{name}: {_label(lab, row)} {r(row)['success_rate']:.0%}"
        for name, rs in rows.items()
        for lab, row in rs.items()
        if r(row)["success_rate"] < SUCCESS_TARGET
    ]
    lowest = min(r(row)["success_rate"] for rs in rows.values() for row in rs.values())
    add(
        0,
        "fails" if low else "holds",
        ("below 95 %: " + "; ".join(low)) if low else f"lowest success share {lowest:.0%}",
    )
    # 1. collisions over every evaluation
    total = sum(e["collisions"] for e in ev)
    add(
        1,
        "holds" if total == 0 else "fails",
        f"{total} collisions in {sum(e['episodes'] for e in ev)} evaluated episodes; follower contacts "
        f"(not modelled): {sum(e['follower_contacts'] for e in ev)}; unverified emergency steps: "
        f"{sum(e['unverified_steps'] for e in ev)}",
    )
    # 2. rule-based fastest with the largest J_int
    if not (have_iqn or have_dqn):
        add(2, "n/a", "no learned policy to compare with")
    else:
        bad, det = [], []
        for name, rs in rows.items():
            rb = r(rs["Rule-based"])
            faster = [k for k, v in rs.items() if k != "Rule-based" and _time(r(v)) <= _time(rb)]
            costlier = [
                k
                for k, v in rs.items()
                if k != "Rule-based" and r(v)["j_interference"] >= rb["j_interference"]
            ]
            if rb["crossing_time"] is None or faster or costlier:
                bad.append(name)
            det.append(
                f"{name}: rule {_ft(rb)}, J {rb['j_interference']:.1f}"
                + (f"; as fast or faster: {', '.join(faster)}" if faster else "")
                + (f"; J as large or larger: {', '.join(costlier)}" if costlier else "")
            )
        add(2, "fails" if bad else "holds", "; ".join(det))
    # 3. DQN slowest
    if not have_dqn:
        add(3, "n/a", "no DQN checkpoint")
    else:
        bad, det = [], []
        for name, rs in rows.items():
            dq = r(rs["DQN"])
            slower = [k for k, v in rs.items() if k != "DQN" and _time(r(v)) >= _time(dq)]
            if slower or dq["crossing_time"] is None:
                bad.append(name)
            det.append(
                f"{name}: DQN {_ft(dq)}" + (f"; as slow or slower: {', '.join(slower)}" if slower else "")
            )
        add(3, "fails" if bad else "holds", "; ".join(det))
    if not have_iqn:
        for k in (4, 5, 6):
            add(k, "n/a", "no IQN checkpoint")
        return out
    # 4. and 5. IQN against the rule-based policy
    ok4, ok5, d4, d5 = True, True, [], []
    for name, rs in rows.items():
        rb, sp, cf = r(rs["Rule-based"]), r(rs["IQN speed"]), r(rs["IQN comfort"])
        ratio_t = _time(sp) / _time(rb) if math.isfinite(_time(rb)) else math.nan
        ratio_j = rb["j_interference"] / sp["j_interference"] if sp["j_interference"] > 0 else math.inf
        ok4 &= bool(ratio_t <= 1.3 and ratio_j >= 2.0)
        d4.append(
            f"{name}: a={rs['IQN speed']['alpha']:g} {_ft(sp)} vs rule {_ft(rb)}: time x{ratio_t:.2f}, "
            f"J {sp['j_interference']:.1f} vs {rb['j_interference']:.1f} (/{ratio_j:.2f})"
        )
        ratio_c = rb["j_interference"] / cf["j_interference"] if cf["j_interference"] > 0 else math.inf
        crossed = cf["crossing_time"] is not None  # standing still has no interference: must cross
        ok5 &= bool(ratio_c >= 3.6 and crossed)
        d5.append(
            f"{name}: a={rs['IQN comfort']['alpha']:g} J {cf['j_interference']:.1f} vs "
            f"{rb['j_interference']:.1f} (/{ratio_c:.2f}), {_ft(cf)}"
        )
    add(4, "holds" if ok4 else "fails", "; ".join(d4))
    add(5, "holds" if ok5 else "fails", "; ".join(d5))
    # 6. monotone in alpha: Spearman over the evaluated alphas, per configuration; decided on the
    #    random-configuration set (the last one), the others shown
    det, decided = [], None
    for name, entries in layout["table"].items():
        alphas = iqn_alphas(entries)
        rs = [ev[entries[f"iqn:{a:g}"]] for a in alphas]
        rho_t = _spearman(alphas, [_time(x) for x in rs])
        rho_j = _spearman(alphas, [x["mean_abs_jerk"] for x in rs])
        f = lambda x: "n/a" if x is None else f"{x:+.2f}"  # noqa: E731
        det.append(f"{name}: rho(alpha, time) = {f(rho_t)}, rho(alpha, |jerk|) = {f(rho_j)}")
        decided = (rho_t, rho_j)
    assert decided is not None
    rho_t, rho_j = decided
    status = "n/a" if rho_t is None or rho_j is None else ("holds" if rho_t < 0 and rho_j > 0 else "fails")
    add(
        6,
        status,
        "Spearman rank correlations (want time < 0, |jerk| > 0; decided on the last): " + "; ".join(det),
    )
    return out


def unverified_table(ev: list[dict[str, Any]], layout: dict[str, Any]) -> dict[str, dict[str, int]]:
    """Per configuration: unverified emergency steps (no PSA jerk existed) per policy key."""
    return {
        name: {k: int(ev[i]["unverified_steps"]) for k, i in entries.items()}
        for name, entries in layout["table"].items()
    }


def tracked_unverified(ev: list[dict[str, Any]], layout: dict[str, Any]) -> tuple[int, int]:
    """(unverified steps, evaluations) over every evaluation that ran with the tracker (all but
    the ``raw`` side of the tracking comparison): 0 expected (issue 11)."""
    raw = {entry["raw"] for entry in layout.get("tracking", {}).values()}
    tracked = [i for i in range(len(ev)) if i not in raw]
    return sum(int(ev[i]["unverified_steps"]) for i in tracked), len(tracked)


def tracking_markdown(ev: list[dict[str, Any]], layout: dict[str, Any], p_coop: float) -> str:
    """Raw (``tracker=False``) against tracked perception, rule-based, per sigma_d."""
    lines = [
        "| sigma_d [m] | perception | unverified steps | J_int | success | time [s] | steps |",
        "|---:|---|---:|---:|---:|---:|---:|",
    ]
    for sd, entry in layout.get("tracking", {}).items():
        for side in ("raw", "tracked"):
            r = ev[entry[side]]
            lines.append(
                f"| {sd} | {side} | {r['unverified_steps']} | {_f(r['j_interference'])} | "
                f"{r['success_rate']:.0%} | {_f(r['crossing_time'])} | {r['steps']} |"
            )
    return "\n".join(lines)


def derive(results: dict[str, Any]) -> dict[str, Any]:
    """Recompute the derived parts of ``results`` (rows, criteria, unverified steps) from its
    evaluations and layout, in place; returns it."""
    ev, layout = results["evaluations"], results["layout"]
    rows = table_rows(ev, layout)
    results["table"] = rows
    results["criteria"] = criteria(ev, rows, layout)
    results["unverified"] = unverified_table(ev, layout)
    return results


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


def fig_all_eval(ev: list[dict[str, Any]], layout: dict[str, Any], path: Path) -> Path:
    plt = _plt()
    name = list(layout["table"])[-1]
    entries = layout["table"][name]
    alphas = iqn_alphas(entries)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    base = {"dqn": ("DQN", "tab:green"), "rule": ("Rule-based", "tab:red")}
    for ax, key, ci, label in (
        (axes[0], "crossing_time", "crossing_time_ci95", "avg. crossing time [s]"),
        (axes[1], "mean_abs_jerk", "mean_abs_jerk_ci95", "avg. |jerk| [m/s^3]"),
    ):
        if alphas:
            rs = [ev[entries[f"iqn:{a:g}"]] for a in alphas]
            y = [math.nan if r[key] is None else r[key] for r in rs]
            e = [r[ci] or 0.0 for r in rs]
            ax.errorbar(alphas, y, yerr=e, marker="o", capsize=3, label="IQN (CVaR alpha)", color="tab:blue")
        for pol, (lab, col) in base.items():
            if pol in entries:
                r = ev[entries[pol]]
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
    edges = np.array(ev[entries["rule"]]["jerk_histogram"]["edges"])
    centres = 0.5 * (edges[1:] + edges[:-1])
    shown = [a for a in alphas if a in (alphas[0], alphas[len(alphas) // 2], alphas[-1])] if alphas else []
    cmap = plt.get_cmap("Blues")
    keys = [f"iqn:{a:g}" for a in shown] + [p for p in ("dqn", "rule") if p in entries]
    for k, key in enumerate(keys):
        counts = np.array(ev[entries[key]]["jerk_histogram"]["counts"], dtype=float)
        dens = counts / max(1.0, counts.sum())
        if key.startswith("iqn:"):
            lab, col = f"IQN alpha={key[4:]}", cmap(0.45 + 0.5 * k / max(1, len(shown)))
        else:
            lab, col = base[key]
        ax.step(centres, dens, where="mid", label=lab, color=col)
    ax.axvspan(-1.5, 1.5, color="tab:green", alpha=0.12, label="RL jerk range")
    ax.set_yscale("log")
    ax.set_xlabel("executed jerk [m/s^3]")
    ax.set_ylabel("fraction of steps")
    ax.set_title("jerk distribution")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def fig_noise(ev: list[dict[str, Any]], layout: dict[str, Any], path: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    levels = sorted(layout["noise"], key=float)
    keys = list(layout["noise"][levels[0]]) if levels else []
    for key in keys:
        y = [ev[layout["noise"][sd][key]]["j_interference"] for sd in levels]
        lab = {"dqn": "DQN", "rule": "Rule-based"}.get(key, f"IQN alpha={key[4:]}")
        style = {"dqn": dict(color="tab:green", ls="--"), "rule": dict(color="tab:red", ls="--")}.get(key, {})
        ax.plot([float(x) for x in levels], y, marker="o", label=lab, **style)
    ax.set_xlabel("perception noise sigma_d [m] (sigma_v = 2 sigma_d)")
    ax.set_ylabel("J_interference")
    ax.set_title("safety interference cost vs noise")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def fig_time_jerk(ev: list[dict[str, Any]], layout: dict[str, Any], path: Path) -> Path:
    plt = _plt()
    js = sorted(layout["jerk"], key=float)
    rs = [ev[layout["jerk"][j]] for j in js]
    x = [float(j) for j in js]
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    t = [math.nan if r["crossing_time"] is None else r["crossing_time"] for r in rs]
    ax.plot(x, t, marker="o", color="tab:blue", label="avg. crossing time")
    pj = sorted(PAPER_TIME_JERK)
    ax.plot(pj, [PAPER_TIME_JERK[j][0] for j in pj], ls=":", color="tab:blue", alpha=0.6, label="paper: time")
    ax.set_xlabel("emergency jerk limit j_emg [m/s^3]")
    ax.set_ylabel("avg. crossing time [s]")
    ax2 = ax.twinx()
    ax2.plot(x, [r["mean_abs_jerk"] for r in rs], marker="+", color="tab:red", label="avg. |jerk|")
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


def _quantiles(agent: Any, obs: dict[str, Any], alpha: float, n: int = 200) -> np.ndarray:
    """(n, n_actions) quantile values of the alpha-policy at the midpoints of n equal tau bins."""
    import torch

    taus = ((torch.arange(n, dtype=torch.float32) + 0.5) / n)[None, :]
    return agent.quantile_values(obs, taus, alpha)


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

    def make(p_coop: float) -> Any:  # the agent's observation (with the policy mask); floats = jerks
        return gym.make(ENV_ID, p_coop=p_coop, **kw).unwrapped

    found = None
    for k in range(budget.nice_seeds):
        seed = episode_seed(budget.seed + 7919, k)
        env = make(1.0)
        obs, info = env.reset(seed=seed)
        jerks: list[float] = []
        run = 0
        for _ in range(int(env.unwrapped.params.time_limit / env.unwrapped.params.dt)):
            mask = info["safe_actions"]
            i = agent.greedy(obs, alpha, mask)
            if not mask[i]:
                import shield

                j = float(shield.emergency_action(info["scene"], env.unwrapped.shield_config).jerk)
            else:
                j = float(env.unwrapped.actions[i])
            obs, _, term, trunc, info = env.step(j)
            jerks.append(j)
            if term or trunc:
                break
            snap = env.unwrapped.snapshot()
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
        env = make(1.0)
        obs, info = env.reset(seed=seed)
        jerks = []
        for _ in range(8):
            obs, _, term, trunc, info = env.step(0.0)
            jerks.append(0.0)
            if term or trunc:
                break
        found = (seed, jerks, obs, env.unwrapped.snapshot())
    seed, jerks, obs_coop, snap = found
    env_nc = make(0.0)
    obs_nc, _ = env_nc.reset(seed=seed)
    for j in jerks:
        obs_nc, _, term, trunc, _ = env_nc.step(j)
        if term or trunc:
            note += " (the non-cooperative replay ended early)"
            break
    names = [f"a={a:+.1f}" for a in env_nc.unwrapped.actions]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), gridspec_kw={"width_ratios": [1.3, 1, 1]})
    axes[0].imshow(render_frame(snap))
    axes[0].axis("off")
    axes[0].set_title(f"situation (cooperative variant), seed {seed}, t={snap['time']:.1f}s", fontsize=9)
    out: dict[str, Any] = {"seed": seed, "steps": len(jerks), "alpha": alpha, "note": note.strip()}
    colors = ("tab:blue", "tab:orange", "tab:green")
    for ax, (title, obs) in zip(
        axes[1:], (("non-cooperative driver", obs_nc), ("cooperative driver", obs_coop)), strict=True
    ):
        q = _quantiles(agent, obs, alpha)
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


# ---- computing the results -----------------------------------------------------------------
def checkpoint_notes(checkpoints: Path) -> tuple[dict[str, str], dict[str, str]]:
    """(usable agent -> checkpoint dir, agent -> note for the report)."""
    ckpt: dict[str, str] = {}
    notes: dict[str, str] = {}
    for agent in ("iqn", "dqn"):
        d = checkpoints / agent
        if not d.exists():
            notes[agent] = f"`{d}` is missing: {agent.upper()} not evaluated"
            continue
        ok, msg = checkpoint_info(agent, d)
        if ok:
            ckpt[agent] = str(d)
            notes[agent] = f"`{d}`: {msg}"
        else:
            notes[agent] = f"`{d}` is unusable ({msg}): {agent.upper()} not evaluated"
    return ckpt, notes


def compute(
    checkpoints: str | Path,
    out: str | Path,
    *,
    budget: Budget = FULL,
    workers: int | None = None,
    progress: bool = True,
    preface: str = "",
) -> dict[str, Any]:
    """Run every evaluation of the report (and the two live figures: the IQN return
    distributions and the episode GIF, written to ``out``); return the JSON-able results with
    their derived parts."""
    import torch

    torch.set_num_threads(1)
    t0, cpu0 = time.perf_counter(), time.process_time()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ckpt, notes = checkpoint_notes(Path(checkpoints))
    plan, layout = build_plan(budget, ckpt)
    workers = default_workers() if workers is None else workers
    summaries = run_many(plan.specs, workers=workers, progress=progress, desc=f"report ({budget.label})")
    t_eval = time.perf_counter() - t0
    results: dict[str, Any] = {
        "format": RESULTS_FORMAT,
        "budget": dataclasses.asdict(budget),
        "checkpoints": notes,
        "evaluated_agents": sorted(ckpt),
        "preface": preface,
        "layout": layout,
        "evaluations": [
            {k: v for k, v in r.items() if k != "records"}
            | {"records": [{k: v for k, v in e.items() if k != "jerk_hist"} for e in r["records"]]}
            for r in summaries
        ],
    }
    derive(results)
    # the live figures need the agent and the simulator
    comfort_alpha = None
    if "iqn" in ckpt:
        comfort_alpha = float(results["table"][list(layout["table"])[-1]]["IQN comfort"]["alpha"])
        from examples.evaluate import load_agent

        agent = load_agent("iqn", ckpt["iqn"])
        results["scenarios_nice"] = fig_scenarios_nice(
            agent, comfort_alpha, budget, out / "scenarios_nice.png"
        )
    else:
        results["scenarios_nice"] = None
        (out / "scenarios_nice.png").unlink(missing_ok=True)
    gif_policy = ("iqn", ckpt["iqn"], comfort_alpha) if comfort_alpha is not None else ("rule", None, 1.0)
    results["gif"] = record_gif(budget, *gif_policy, out / "episode.gif")  # type: ignore[arg-type]
    results["run"] = {
        "workers": workers,
        "wall_s": time.perf_counter() - t0,
        "evaluation_wall_s": t_eval,
        "main_process_cpu_s": time.process_time() - cpu0,
        "python": platform.python_version(),
        "cores": os.cpu_count(),
        "revision": git_revision(),
    }
    return results


# ---- rendering (from results.json alone) ----------------------------------------------------
def _f(x: Any, nd: int = 2) -> str:
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{nd}f}"


def table_markdown(ev: list[dict[str, Any]], rows: dict[str, Any]) -> str:
    names = list(rows)
    paper_idx = {c[0]: i for i, c in enumerate(TABLE_CONFIGS[:3])}
    head = "| Policy | alpha | " + " | ".join(f"{n}: time [s] [success] | {n}: J_int" for n in names) + " |"
    lines = [head, "|" + "---|" * (2 + 2 * len(names))]
    for lab in LABELS:
        alphas = {rows[n][lab]["alpha"] for n in names if lab in rows[n]}
        cells = [lab, ", ".join(f"{a:g}" for a in sorted(alphas)) if alphas and None not in alphas else "—"]
        for n in names:
            paper = PAPER_TABLE[lab][paper_idx[n]] if n in paper_idx else None
            if lab not in rows[n]:
                cells += [
                    "not evaluated" + (f" (paper {paper[0]:.2f})" if paper else ""),
                    "not evaluated" + (f" (paper {paper[1]:.2f})" if paper else ""),
                ]
                continue
            r, a = ev[rows[n][lab]["eval"]], rows[n][lab]["alpha"]
            t = _f(r["crossing_time"])
            if a is not None and len(alphas) > 1:
                t = f"{t} (a={a:g})"
            t = f"{t} [{r['success_rate']:.0%}]"  # the time is over the episodes that reached the goal
            cells += [
                t + (f" (paper {paper[0]:.2f})" if paper else ""),
                _f(r["j_interference"]) + (f" (paper {paper[1]:.2f})" if paper else ""),
            ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def unverified_markdown(results: dict[str, Any]) -> str:
    table, rows = results["unverified"], results["table"]
    names = list(table)
    keys: list[str] = []
    for n in names:
        keys += [k for k in table[n] if k not in keys]
    lines = [
        "| policy | " + " | ".join(names) + " |",
        "|" + "---|" * (1 + len(names)),
    ]
    for k in keys:
        lab = {"dqn": "DQN", "rule": "Rule-based"}.get(k, f"IQN alpha={k[4:]}")
        lines.append(f"| {lab} | " + " | ".join(str(table[n].get(k, "—")) for n in names) + " |")
    ev = results["evaluations"]
    steps = [
        sum(ev[i]["steps"] for i in results["layout"]["table"][n].values())
        for n in names
        if rows.get(n) is not None
    ]
    lines.append("| (all steps of the configuration) | " + " | ".join(str(x) for x in steps) + " |")
    return "\n".join(lines)


def table_text(ev: list[dict[str, Any]], rows: dict[str, Any]) -> str:
    lines = []
    for n, rs in rows.items():
        lines.append(f"== {n}")
        lines.append(
            f"   {'policy':<12} {'alpha':>5} {'time[s]':>8} {'J_int':>8} {'|jerk|':>7} {'success':>7}"
        )
        for lab, row in rs.items():
            s, a = ev[row["eval"]], row["alpha"]
            lines.append(
                f"   {lab:<12} {'' if a is None else f'{a:g}':>5} {_f(s['crossing_time']):>8} "
                f"{_f(s['j_interference']):>8} {_f(s['mean_abs_jerk']):>7} {s['success_rate']:>7.2f}"
            )
    return "\n".join(lines)


def all_results_markdown(ev: list[dict[str, Any]]) -> str:
    lines = [
        "| policy | alpha | j_emg | sigma_d | p_coop | episodes | success | time [s] | J_int | mean abs jerk "
        "| timeouts | collisions | follower contacts | unverified |",
        "|" + "---|" * 14,
    ]
    for r in ev:
        s = r["spec"]
        sd = "random" if s["sigma_d"] is None else f"{s['sigma_d']:g}"
        pc = "random" if s["p_coop"] is None else f"{s['p_coop']:g}"
        lines.append(
            f"| {s['policy']} | {s['alpha']:g} | {s['j_emg']:g} | {sd} | {pc} | {r['episodes']} | "
            f"{r['success_rate']:.2f} | {_f(r['crossing_time'])} | {_f(r['j_interference'])} | "
            f"{_f(r['mean_abs_jerk'])} ± {_f(r['mean_abs_jerk_ci95'])} | {r['timeouts']} | "
            f"{r['collisions']} | {r['follower_contacts']} | {r['unverified_steps']} |"
        )
    return "\n".join(lines)


CAPTIONS = {
    "all_eval": "Random-configuration set. Left: crossing time vs alpha; middle: mean |jerk| (95% CI) vs "
    "alpha; right: executed jerk distribution (green band: RL jerk range; outside: emergency interference).",
    "alpha_noise_cost": "J_interference vs sigma_d (p_coop = {p:g}).",
    "time_jerk": "Rule-based policy vs emergency jerk limit (random-configuration set); dotted: paper.",
    "scenarios_nice": "IQN return distributions (filled: the action with the highest CVaR) in one situation "
    "with a cooperative (yielding) and a non-cooperative driver (same seed and ego jerks).",
}


def render(results: dict[str, Any], out: str | Path) -> Path:
    """Write ``REPORT.md`` and the three summary figures from ``results`` alone (no evaluation)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    b, ev, layout, rows = results["budget"], results["evaluations"], results["layout"], results["table"]
    figs = {
        "all_eval": fig_all_eval(ev, layout, out / "all_eval.png").name,
        "alpha_noise_cost": fig_noise(ev, layout, out / "alpha_noise_cost.png").name,
        "time_jerk": fig_time_jerk(ev, layout, out / "time_jerk.png").name,
    }
    nice, gif, run = results.get("scenarios_nice"), results["gif"], results["run"]
    if nice:
        figs["scenarios_nice"] = "scenarios_nice.png"
    quick = b["label"] != "full"
    md = [f"# Evaluation report (paper section VI-B){' — QUICK RUN' if quick else ''}", ""]
    if quick:
        md += [
            f"> **{b['label'].upper()} RUN**: {b['episodes']} episodes per configuration, alphas "
            f"{', '.join(f'{a:g}' for a in b['alphas'])}, noise levels "
            f"{', '.join(f'{x:g}' for x in b['noise_levels'])}, jerk limits "
            f"{', '.join(f'{x:g}' for x in b['jerk_limits'])}"
            + (f", env overrides {b['env']}" if b["env"] else "")
            + ". Numbers are indicative only; run `make demo` (without QUICK) for the full protocol.",
            "",
        ]
    left_out = [a for a in ("iqn", "dqn") if a not in results["evaluated_agents"]]
    if left_out:
        md += [
            "> **Not evaluated: "
            + ", ".join(a.upper() for a in left_out)
            + "**: "
            + "; ".join(results["checkpoints"][a] for a in left_out)
            + ". Its rows read 'not evaluated' and the criteria that need it are n/a.",
            "",
        ]
    if results.get("preface"):
        md += [results["preface"], ""]
    md += [
        "## Setup",
        "",
        f"* Benchmark: {b['episodes']} seeded scenarios per configuration (seed {b['seed']}; episode i: "
        "crossing for even i, merging for odd i; traffic p_new and desired speeds, geometry, occluders and "
        "start state drawn from the episode seed; the same scenarios for every policy). sigma_v = 2 sigma_d. "
        "Random-configuration set: sigma_d in {0, 1, 2} m, p_coop in {0.1, 0.4, 0.7} drawn per episode.",
        f'* Policies act behind `ShieldWrapper(mode="eval")`; emergency jerk limit j_emg = {b["j_emg"]:g} '
        "m/s^3 (except in the jerk-limit sweep). IQN acts greedily on CVaR_alpha (midpoint taus), DQN on Q, "
        "both over A_PSA; the rule-based policy takes the fastest PSA action.",
        "* Time = mean crossing time of the episodes that reached the goal (— if none did), with the share "
        "of the episodes that did in brackets; J_int = sum of a_emg^2 / episodes; mean |jerk| over all "
        "executed steps (95% CI over episodes).",
        *[f"* {a.upper()} checkpoint: {m}" for a, m in results["checkpoints"].items()],
        f"* Run: {len(ev)} distinct evaluations, {sum(r['episodes'] for r in ev)} episodes, "
        f"{run['workers']} worker processes, {run['wall_s']:.0f} s wall ({run['evaluation_wall_s']:.0f} s "
        f"evaluation), Python {run['python']} on {run['cores']} cores, revision {run['revision'][:12]}. "
        "REPORT.md is rendered from results.json (`python -m examples.report --render-only`).",
        "",
        "## Table I",
        "",
        "Best alpha per metric among the evaluated alphas that reach the goal in >= 95 % of the episodes "
        "(when none does: among those with the highest success share); speed: lowest time, comfort: lowest "
        "J_int. Paper values in parentheses (the paper reports no failures).",
        "",
        table_markdown(ev, rows),
        "",
        "## The paper's claims (issue 12's criteria)",
        "",
        "| criterion | status | numbers |",
        "|---|---|---|",
        *[f"| {c['criterion']} | **{c['status']}** | {c['detail']} |" for c in results["criteria"]],
        "",
        "## Unverified steps per configuration",
        "",
        "Emergency steps at which no jerk was PSA (the shield's fallback; with fresh perception noise the "
        "worst case can jump outside last step's prediction). Table I configurations, every evaluated "
        "policy.",
        "",
        unverified_markdown(results),
        "",
        "## Raw against tracked perception (issue 11)",
        "",
        f"Rule-based policy, p_coop = {b['noise_p_coop']:g}, the benchmark episodes: the simulator hands "
        "the shield tracked scenes (`shield.Tracker`, the default) or the raw measurement of each step "
        "(`tracker=False`). Unverified steps = emergency steps at which no jerk was PSA.",
        "",
        tracking_markdown(ev, layout, b["noise_p_coop"]),
        "",
        "Unverified steps over every tracked evaluation of this report: "
        "{} in {} evaluations.".format(*tracked_unverified(ev, layout)),
        "",
        "## Figures",
        "",
    ]
    for key in ("all_eval", "alpha_noise_cost", "time_jerk", "scenarios_nice"):
        md += [f"### {key}", ""]
        if key in figs:
            md += [f"![{key}]({figs[key]})", "", CAPTIONS[key].format(p=b["noise_p_coop"])]
            if key == "scenarios_nice" and nice:
                md += [
                    "",
                    f"Seed {nice['seed']}, after {nice['steps']} steps, alpha = {nice['alpha']:g}: chosen "
                    f"action non-cooperative {nice['non-cooperative driver']['chosen']}, cooperative "
                    f"{nice['cooperative driver']['chosen']}. {nice['note']}",
                ]
        else:
            md.append("*skipped: needs the IQN checkpoint (learned return distributions)*")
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
        "## All evaluations",
        "",
        all_results_markdown(ev),
        "",
    ]
    path = out / "REPORT.md"
    path.write_text("\n".join(md))
    return path


def print_summary(results: dict[str, Any], out: Path) -> None:
    for agent, note in results["checkpoints"].items():  # which checkpoint, or why it was left out
        print(f"{agent.upper()} checkpoint: {note}")
    print()
    print(table_text(results["evaluations"], results["table"]))
    print()
    for c in results["criteria"]:
        print(f"[{c['status']:>5}] {c['criterion']}: {c['detail']}")
    ev, layout = results["evaluations"], results["layout"]
    n_unv, n_ev = tracked_unverified(ev, layout)
    print(f"\nunverified steps, tracked evaluations: {n_unv} in {n_ev} evaluations (0 expected)")
    for sd, entry in layout.get("tracking", {}).items():
        raw, tr = ev[entry["raw"]], ev[entry["tracked"]]
        print(
            f"  rule-based sigma_d={sd}: unverified raw {raw['unverified_steps']} / tracked "
            f"{tr['unverified_steps']}; J_int {_f(raw['j_interference'])} / {_f(tr['j_interference'])}; "
            f"success {raw['success_rate']:.0%} / {tr['success_rate']:.0%}; time "
            f"{_f(raw['crossing_time'])} / {_f(tr['crossing_time'])} s"
        )
    print(f"\nreport: {out / 'REPORT.md'}  ({results['run']['wall_s']:.0f} s)")


def make_report(
    checkpoints: str | Path = "checkpoints",
    out: str | Path = "report",
    *,
    budget: Budget = FULL,
    workers: int | None = None,
    progress: bool = True,
    preface: str = "",
) -> dict[str, Any]:
    """Evaluate (:func:`compute`), write ``results.json``, render ``REPORT.md`` from it."""
    out = Path(out)
    results = compute(checkpoints, out, budget=budget, workers=workers, progress=progress, preface=preface)
    to_json(results, out / "results.json")
    render(results, out)
    print_summary(results, out)
    return results


def rerender(out: str | Path = "report") -> dict[str, Any]:
    """Rebuild ``REPORT.md`` (and the summary figures, the derived table and criteria in
    ``results.json``) from ``OUT/results.json`` without evaluating anything."""
    import json

    out = Path(out)
    path = out / "results.json"
    if not path.is_file():
        raise SystemExit(f"{path}: no results to render (run the report without --render-only first)")
    results = json.loads(path.read_text())
    if results.get("format") != RESULTS_FORMAT:
        raise SystemExit(f"{path}: format {results.get('format')!r}, expected {RESULTS_FORMAT!r}: re-run it")
    derive(results)
    to_json(results, path)
    render(results, out)
    print_summary(results, out)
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
    p.add_argument(
        "--render-only",
        action="store_true",
        help="rebuild REPORT.md from OUT/results.json without evaluating",
    )
    p.add_argument("--episodes", type=int, default=None, help="override the episodes per configuration")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    if args.render_only:
        rerender(args.out)
        return 0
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
