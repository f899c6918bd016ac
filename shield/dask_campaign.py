"""Alias of :mod:`shield.testing.dask_campaign` (``fuzz --dask`` campaigns on a Dask cluster),
kept so that ``from shield.dask_campaign import run_on_dask`` goes on working. Importing it
imports the campaign engine, not Dask (Dask is imported when a campaign runs)."""

from __future__ import annotations

from .testing.dask_campaign import cluster_client, cluster_threads, run_on_dask

__all__ = ["cluster_client", "cluster_threads", "run_on_dask"]
