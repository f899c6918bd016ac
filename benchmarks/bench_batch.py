"""Throughput of ``shield.batch.safe_action_masks`` (the vectorised batch API).

Two scene distributions, generated directly as arrays (building 100k ``Scene`` objects would
take longer than checking them):

``crossing``
    ``bench_shield.random_scene`` in numpy: 2 zones, 2 lanes, 3 tracks per lane with
    perception noise and lengths, finite visibility (ghosts on both lanes), a front vehicle.
``mixed``
    the broader distribution of ``tests/test_batch.py``: 0-3 zones with holes in the slot
    masks, 0-3 tracks per lane, exact boxes, unknown lengths, fully visible lanes, ghosts at
    the zone, the front vehicle on 60% of rows, ego states at their limits.

Reported: rows and scene-action checks per second (wall clock and thread CPU time, the best
of ``repeats`` calls on the same batch; each call does all the work, nothing is cached), the
construction time of the batch, the fraction of rows that took the scalar path, and a
cross-check of ``verify`` rows against the scalar ``safe_action_mask`` (must be 0 mismatches).

Run: ``python benchmarks/bench_batch.py [--n 100000] [--dist crossing|mixed|both]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from shield import Config  # noqa: E402
from shield.batch import BatchScenes, safe_action_masks  # noqa: E402
from shield.verifier import safe_action_mask  # noqa: E402


def crossing_arrays(n: int, seed: int = 0) -> dict[str, Any]:
    """Arrays of ``n`` crossing-like scenes (``bench_shield.random_scene``'s distribution)."""
    rng = np.random.default_rng(seed)
    e1 = rng.uniform(2.0, 30.0, n)
    enter = np.stack([e1, e1 + 3.5], axis=1)
    exit_ = np.stack([e1 + rng.uniform(6.0, 9.0, n), e1 + rng.uniform(9.5, 12.5, n)], axis=1)
    shape3 = (n, 2, 3)
    return {
        "ego_v": rng.uniform(0.0, 12.0, n),
        "ego_a": rng.uniform(-3.0, 1.5, n),
        "zone_enter": enter,
        "zone_exit": exit_,
        "zone_length_on_lane": np.full((n, 2), 3.5),
        "zone_mask": np.ones((n, 2), dtype=bool),
        "lane_v_max": rng.uniform(10.0, 14.0, (n, 2)),
        "lane_visible_until": rng.uniform(15.0, 80.0, (n, 2)),
        "track_d": rng.uniform(-2.0, 70.0, shape3),
        "track_v": rng.uniform(0.0, 12.0, shape3),
        "track_sigma_d": rng.uniform(0.0, 0.6, shape3),
        "track_sigma_v": rng.uniform(0.0, 1.2, shape3),
        "track_length": np.full(shape3, 4.5),
        "track_mask": np.ones(shape3, dtype=bool),
        "front_gap": rng.uniform(5.0, 60.0, n),
        "front_v": rng.uniform(0.0, 12.0, n),
        "front_sigma_d": np.full(n, 0.3),
        "front_sigma_v": np.full(n, 0.6),
        "front_mask": np.ones(n, dtype=bool),
    }


def mixed_arrays(n: int, seed: int = 0, cfg: Config | None = None) -> dict[str, Any]:
    """Arrays of ``n`` scenes of the broad test distribution (3 zone slots, 3 track slots)."""
    cfg = Config() if cfg is None else cfg
    rng = np.random.default_rng(seed)
    nz, nt = 3, 3

    def mix(shape: Any, *choices: tuple[float, Any]) -> np.ndarray:
        out = np.array(choices[-1][1], dtype=float) * np.ones(shape)
        u = rng.random(shape)
        acc = 0.0
        for p, vals in choices[:-1]:
            out = np.where((u >= acc) & (u < acc + p), vals, out)
            acc += p
        return out

    ego_v = mix(n, (0.1, 0.0), (0.1, cfg.v_max), (1.0, rng.uniform(0, cfg.v_max, n)))
    ego_a = mix(n, (0.1, cfg.a_min), (0.1, cfg.a_max), (1.0, rng.uniform(cfg.a_min, cfg.a_max, n)))
    zmask = rng.random((n, nz)) < 0.55
    enter = rng.uniform(-12, 70, (n, nz))
    shape3 = (n, nz, nt)
    tsv = mix(shape3, (0.3, 0.0), (1.0, rng.uniform(0, 1.0, shape3)))
    box = rng.random(shape3) < 0.1
    lo_d = rng.uniform(-20, 90, shape3)
    lo_v = rng.uniform(0, 12, shape3)
    bounds = np.stack(
        [lo_d, lo_d + rng.uniform(0, 5, shape3), lo_v, lo_v + rng.uniform(0, 5, shape3)], axis=-1
    )
    fsv = mix(n, (0.3, 0.0), (1.0, rng.uniform(0, 1, n)))
    return {
        "ego_v": ego_v,
        "ego_a": ego_a,
        "zone_enter": enter,
        "zone_exit": enter + rng.uniform(1, 20, (n, nz)),
        "zone_length_on_lane": mix((n, nz), (0.5, np.nan), (1.0, rng.uniform(2, 12, (n, nz)))),
        "zone_mask": zmask,
        "lane_v_max": rng.uniform(4, 18, (n, nz)),
        "lane_visible_until": mix((n, nz), (0.4, np.inf), (0.1, 0.0), (1.0, rng.uniform(-5, 90, (n, nz)))),
        "track_d": rng.uniform(-30, 110, shape3),
        "track_v": np.maximum(rng.uniform(-1, 18, shape3), -cfg.k * tsv),
        "track_sigma_d": mix(shape3, (0.3, 0.0), (1.0, rng.uniform(0, 1.0, shape3))),
        "track_sigma_v": tsv,
        "track_length": mix(shape3, (0.5, np.nan), (1.0, rng.uniform(3, 6, shape3))),
        "track_mask": rng.random(shape3) < 0.5,
        "track_bounds": np.where(box[..., None], bounds, np.nan),
        "front_gap": rng.uniform(-3, 70, n),
        "front_v": np.maximum(rng.uniform(-1, 18, n), -cfg.k * fsv),
        "front_sigma_d": mix(n, (0.3, 0.0), (1.0, rng.uniform(0, 1, n))),
        "front_sigma_v": fsv,
        "front_mask": rng.random(n) < 0.6,
    }


def bench_batch(
    n: int = 100_000,
    seed: int = 0,
    dist: str = "crossing",
    repeats: int = 5,
    verify: int = 2000,
    config: Config | None = None,
) -> dict[str, Any]:
    """Measure ``safe_action_masks`` on ``n`` rows; print a summary line, return the numbers."""
    cfg = Config() if config is None else config
    arrays = crossing_arrays(n, seed) if dist == "crossing" else mixed_arrays(n, seed, cfg)
    t0 = time.perf_counter()
    batch = BatchScenes(**arrays)
    t_build = time.perf_counter() - t0
    safe_action_masks(batch.take(np.arange(min(n, 1000))), cfg)  # warm-up
    walls, cpus = [], []
    stats: dict[str, Any] = {}
    masks = None
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.thread_time()
        masks = safe_action_masks(batch, cfg, stats=stats)
        cpus.append(time.thread_time() - c0)
        walls.append(time.perf_counter() - w0)
    assert masks is not None
    checks = n * len(cfg.actions)
    wall, cpu = min(walls), min(cpus)
    mismatches = 0
    rows = np.random.default_rng(seed + 1).choice(n, size=min(verify, n), replace=False) if n else []
    for i in rows:
        mismatches += tuple(bool(x) for x in masks[i]) != safe_action_mask(batch.scene(int(i)), cfg)
    out = {
        "dist": dist,
        "rows": n,
        "checks": checks,
        "build_s": t_build,
        "wall_s": wall,
        "cpu_s": cpu,
        "wall_median_s": float(np.median(walls)),
        "checks_per_s_wall": checks / wall if wall else float("inf"),
        "checks_per_s_cpu": checks / cpu if cpu else float("inf"),
        "fallback_rows": stats.get("fallback_rows", 0),
        "fallback_checks": stats.get("fallback_checks", 0),
        "safe_fraction": float(masks.mean()) if masks.size else 0.0,
        "verified_rows": len(rows),
        "mismatches": mismatches,
    }
    print(
        f"batch ({dist}, N={n}, {len(cfg.actions)} actions): "
        f"{out['checks_per_s_wall'] / 1e6:.2f} M checks/s wall (best of {repeats}; median "
        f"{checks / out['wall_median_s'] / 1e6:.2f}), {out['checks_per_s_cpu'] / 1e6:.2f} M/s thread CPU; "
        f"build {t_build * 1e3:.0f} ms; scalar path {out['fallback_rows']} rows "
        f"({out['fallback_rows'] / max(n, 1):.2e}); safe {out['safe_fraction']:.2f}; "
        f"{mismatches} mismatches in {len(rows)} rows checked against the scalar API"
    )
    return out


def break_even(seed: int = 0, sizes: tuple[int, ...] = (1, 8, 64, 512, 4096)) -> None:
    """Per-scene cost of the batch API against the scalar ``safe_action_mask`` on the same
    scenes (crossing distribution, ``Scene`` objects packed with ``from_scenes`` as a caller
    holding scenes must): where vectorising pays."""
    import random

    from benchmarks.bench_shield import random_scene  # type: ignore[import-not-found]

    rng = random.Random(seed)
    cfg = Config()
    for n in sizes:
        scenes = [random_scene(rng) for _ in range(n)]
        reps = max(1, 4096 // n)
        t0 = time.thread_time()
        for _ in range(reps):
            for sc in scenes:
                safe_action_mask(sc, cfg)
        scalar = (time.thread_time() - t0) / (reps * n)
        t0 = time.thread_time()
        for _ in range(reps):
            safe_action_masks(BatchScenes.from_scenes(scenes), cfg)
        batch = (time.thread_time() - t0) / (reps * n)
        print(
            f"N={n:5d}: scalar {scalar * 1e6:8.1f} us/scene, batch (from_scenes + masks) "
            f"{batch * 1e6:8.1f} us/scene: batch/scalar {batch / scalar:6.2f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--n", type=int, default=100_000, help="rows (scenes)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--dist", choices=["crossing", "mixed", "both"], default="both")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--verify", type=int, default=2000, help="rows cross-checked with the scalar API")
    parser.add_argument("--break-even", action="store_true", help="per-scene cost against the scalar API")
    args = parser.parse_args()
    if args.break_even:
        break_even(args.seed)
        return
    for dist in ("crossing", "mixed") if args.dist == "both" else (args.dist,):
        bench_batch(args.n, args.seed, dist, args.repeats, args.verify)


if __name__ == "__main__":
    main()
