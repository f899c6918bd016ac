"""Falsification campaigns on a Dask cluster: ``python -m shield fuzz --dask local|tcp://HOST:PORT``.

The campaign of :func:`shield.testing.falsify.run_campaign` is split into the same stride partitions as
``--jobs N`` (:func:`shield.testing.falsify.partitions`: part ``w`` runs scenes ``w, w + N, ...``), each
partition one Dask task (:func:`shield.testing.falsify.campaign_worker`), and the parts are merged by
:func:`shield.testing.falsify.merge_results`. Every scene is a deterministic function of ``(seed, index)``,
so for the same seed, partition count and ``--max-scenes`` a Dask run finds the same
counterexamples and the same totals as ``--jobs`` (with a ``--budget`` that stops the parts, the
scenes reached depend on the machines' speed, as with ``--jobs``).

``address``: ``"local"`` starts a :class:`distributed.LocalCluster` on this machine (``workers``
processes, one thread each, bound to 127.0.0.1, no dashboard) and closes it afterwards; anything
else is the address of a running scheduler (``tcp://10.0.0.5:8786``), whose workers must be able
to import the same version of ``shield`` (``pip install proactive-shield`` on each). Needs the
``dask`` extra (``pip install "proactive-shield[dask]"``); this module imports Dask only when a
campaign runs, so ``import shield`` never does.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from . import falsify


def cluster_client(address: str, workers: int | None = None) -> tuple[Any, Any]:
    """``(client, cluster)`` for ``address`` (``cluster`` is ``None`` for an existing one)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError('--dask needs Dask: pip install "proactive-shield[dask]"') from exc
    if address == "local":
        cluster = LocalCluster(  # type: ignore[no-untyped-call]
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        )
        return Client(cluster), cluster  # type: ignore[no-untyped-call]
    return Client(address), None  # type: ignore[no-untyped-call]


def cluster_threads(client: Any) -> int:
    """The number of worker threads the scheduler knows of (at least 1)."""
    info = client.scheduler_info()
    return max(1, sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values()))


def run_on_dask(
    address: str,
    kwargs: dict[str, Any],
    parts: int | None = None,
    *,
    tick: Callable[[int, int], None] | None = None,
    poll: float = 0.2,
) -> tuple[falsify.CampaignResult, int]:
    """Run the campaign ``run_campaign(**kwargs)`` as ``parts`` Dask tasks (default: one per
    worker thread of the cluster) on ``address``; returns the merged result and ``parts``.
    ``tick(done, parts)`` is called while the tasks run (a progress bar)."""
    client, cluster = cluster_client(address, parts)
    try:
        n = parts if parts is not None else cluster_threads(client)
        futures = [
            client.submit(falsify.campaign_worker, part, pure=False, key=f"shield-fuzz-part-{w}-of-{n}")
            for w, part in enumerate(falsify.partitions(kwargs, n))
        ]
        while True:
            done = sum(f.done() for f in futures)
            if tick is not None:
                tick(done, n)
            if done == n:
                break
            time.sleep(poll)
        results = client.gather(futures)  # re-raises a task's exception here
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return falsify.merge_results(results), n
