"""Latency of ``shield.safe_actions`` and batch throughput on randomised scenes.

Scenes: 2 zones, 2 lanes, 6 tracks (3 per lane) with perception noise, finite visibility
(ghosts on both lanes) and a front vehicle. Every call gets a fresh scene (no caching across
calls); the scalar path is the one the tests verify. ``shield.Tracker.update`` is timed per
measured track on sequences of fresh-noise measurements of the same crossing (ids on every
track). Run: ``python benchmarks/bench_shield.py``.
"""

from __future__ import annotations

import argparse
import random
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import shield  # noqa: E402


def random_scene(rng: random.Random) -> shield.Scene:
    """A crossing-like scene with everything the shield checks."""
    e1 = rng.uniform(2.0, 30.0)
    zones = (
        shield.Zone(e1, e1 + rng.uniform(6.0, 9.0), "near", 3.5),
        shield.Zone(e1 + 3.5, e1 + rng.uniform(9.5, 12.5), "far", 3.5),
    )
    lanes = tuple(
        shield.Lane(
            lane_id,
            rng.uniform(10.0, 14.0),
            rng.uniform(15.0, 80.0),
            tuple(
                shield.Track(
                    rng.uniform(-2.0, 70.0),
                    rng.uniform(0.0, 12.0),
                    rng.uniform(0.0, 0.6),
                    rng.uniform(0.0, 1.2),
                    4.5,
                )
                for _ in range(3)
            ),
        )
        for lane_id in ("near", "far")
    )
    front = shield.FrontVehicle(rng.uniform(5.0, 60.0), rng.uniform(0.0, 12.0), 0.3, 0.6)
    ego = shield.Ego(rng.uniform(0.0, 12.0), rng.uniform(-3.0, 1.5))
    return shield.Scene(ego, zones, lanes, front)


def bench_scalar(n: int, seed: int) -> list[float]:
    rng = random.Random(seed)
    scenes = [random_scene(rng) for _ in range(n)]
    config = shield.Config()
    for sc in scenes[:200]:  # warm-up
        shield.safe_actions(sc, config)
    times = []
    clock = time.perf_counter_ns
    for sc in scenes:
        t0 = clock()
        shield.safe_actions(sc, config)
        times.append((clock() - t0) / 1e3)
    return times


def tracked_sequence(
    rng: random.Random, steps: int, config: shield.Config
) -> list[tuple[shield.Scene, float]]:
    """``steps`` measurements of one crossing (2 zones, 2 lanes, 3 tracks each with ids, fresh
    noise every step, a front vehicle) and the jerk executed before each (``None`` first)."""
    base = random_scene(rng)
    ego = base.ego
    moved = 0.0
    out: list[tuple[shield.Scene, float]] = []
    jerk: float | None = None
    truth = {(ln.id, i): (t.d, min(t.v, ln.v_max)) for ln in base.lanes for i, t in enumerate(ln.tracks)}
    for _ in range(steps):
        lanes = []
        for ln in base.lanes:
            tracks = []
            for i in range(3):
                d, v = truth[(ln.id, i)]
                sd, sv = 0.4, 0.3
                noisy_v = max(v + rng.uniform(-2.0, 2.0) * sv, -2.9 * sv)
                tracks.append(shield.Track(d + rng.uniform(-2.0, 2.0) * sd, noisy_v, sd, sv, 4.5, id=i))
            lanes.append(shield.Lane(ln.id, ln.v_max, ln.visible_until, tuple(tracks)))
        zones = tuple(
            shield.Zone(z.enter - moved, z.exit - moved, z.lane, z.length_on_lane) for z in base.zones
        )
        front = base.front
        assert front is not None
        f = shield.FrontVehicle(front.gap + 30.0, front.v, front.sigma_d, front.sigma_v, id="front")
        out.append((shield.Scene(ego, zones, tuple(lanes), f), jerk))
        jerk = rng.choice(config.actions)
        dist, ego = shield.advance_ego(ego, jerk, config.dt, config)
        moved += dist
        truth = {key: (d - v * config.dt, v) for key, (d, v) in truth.items()}
    return out


def bench_tracker(n: int, seed: int) -> list[float]:
    """Microseconds per measured track of ``Tracker.update`` (6 tracks and a front vehicle
    per scene), one value per update."""
    rng = random.Random(seed)
    config = shield.Config()
    sequences = [tracked_sequence(rng, 20, config) for _ in range(max(1, n // 20))]
    clock = time.perf_counter_ns
    per_track = []
    for k, seq in enumerate(sequences):
        tracker = shield.Tracker(config)
        for scene, jerk in seq:
            t0 = clock()
            tracker.update(scene, jerk)
            if k > 0:  # the first sequence warms up
                per_track.append((clock() - t0) / 1e3 / 6)
    return per_track


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n", type=int, default=5000, help="scenes for the scalar latency")
    parser.add_argument("--batch", type=int, default=100_000, help="rows for the batch throughput")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    times = bench_scalar(args.n, args.seed)
    q = statistics.quantiles(times, n=20)
    print(
        f"safe_actions (3 actions, 2 zones, 2 lanes, 6 tracks, ghosts, front): "
        f"median {statistics.median(times):.1f} us, p5 {q[0]:.1f} us, p95 {q[-1]:.1f} us"
        f" over {len(times)} scenes"
    )
    per_track = bench_tracker(args.n, args.seed)
    q = statistics.quantiles(per_track, n=20)
    print(
        f"Tracker.update (2 lanes, 6 tracks with ids, fresh noise, front): "
        f"median {statistics.median(per_track):.1f} us per track, p5 {q[0]:.1f}, p95 {q[-1]:.1f}"
        f" over {len(per_track)} updates"
    )
    try:
        from benchmarks.bench_batch import bench_batch  # type: ignore[import-not-found]
    except ImportError:
        print("batch: shield.batch not available")
        return
    bench_batch(args.batch, args.seed)


if __name__ == "__main__":
    main()
