"""Falsification campaigns on Dask (issue 14, item 4): the same counterexamples and totals as the
``--jobs`` partitions, on a distributed.LocalCluster; the command line's ``--dask``."""

from __future__ import annotations

import dataclasses
import functools
import os
import subprocess
import sys
from pathlib import Path

import pytest

from shield.testing import falsify as F

distributed = pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[1]
# a deliberately broken shield (told no margins): counterexamples in the first few scenes
CAMPAIGN = {
    "seed": 2029,
    "max_scenes": 4,
    "kinds": (("random", 0.3), ("boundary", 0.7)),
    "shield_config": functools.partial(dataclasses.replace, sg_t=0.0, sg_d=0.0),
    "horizon": 6.0,
}


def totals(stats: F.CampaignStats) -> dict[str, object]:
    return {k: v for k, v in stats.to_dict().items() if k != "seconds"}


def test_dask_finds_the_same_counterexamples_and_totals_as_the_jobs_partitions():
    parts = 3
    # what `--jobs 3` runs: the same partitions, one process each (here one after the other)
    reference = F.merge_results([F.campaign_worker(p) for p in F.partitions(CAMPAIGN, parts)])
    assert reference.counterexamples, "the broken shield must be caught (else the comparison says little)"
    from shield.testing.dask_campaign import run_on_dask

    ticks: list[tuple[int, int]] = []
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        got, n = run_on_dask(
            cluster.scheduler_address, CAMPAIGN, parts, tick=lambda d, m: ticks.append((d, m))
        )
    assert n == parts
    assert totals(got.stats) == totals(reference.stats)
    assert [c.to_dict() for c in got.counterexamples] == [c.to_dict() for c in reference.counterexamples]
    assert ticks and ticks[-1] == (parts, parts) and all(m == parts for _, m in ticks)


def fuzz(*args: str, tmp: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "shield",
            "fuzz",
            "--budget",
            "600",
            "--seed",
            "3",
            "--max-scenes",
            "3",
            "--no-progress",
            *args,
        ],
        capture_output=True,
        text=True,
        cwd=tmp,
        env=env,
        timeout=600,
    )


def test_cli_dask_local_equals_jobs(tmp_path: Path):
    jobs = fuzz("--jobs", "2", tmp=tmp_path)
    dask = fuzz("--dask", "local", "--jobs", "2", tmp=tmp_path)
    assert jobs.returncode == dask.returncode == 0, dask.stderr
    assert "on Dask (local)" in dask.stdout

    def body(out: str) -> list[str]:  # everything but the header and the wall time
        return [ln for ln in out.splitlines()[1:] if not ln.startswith("time:")]

    assert body(dask.stdout) == body(jobs.stdout)
    assert "scenes tried:              6" in dask.stdout


def test_cli_rejects_a_bad_dask_address(tmp_path: Path):
    bad = fuzz("--dask", "somewhere", tmp=tmp_path)
    assert bad.returncode == 2 and "--dask" in bad.stderr and "Traceback" not in bad.stderr
