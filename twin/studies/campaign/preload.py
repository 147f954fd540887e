"""A Dask worker preload: ``dask worker ... --preload twin.studies.campaign.preload``.

Source: Zhou, Lin, Yi, IEEE Access; see :mod:`twin.studies.campaign`.
When the worker starts, :func:`dask_setup` imports what a campaign's runs import and loads
the reference kernels from numba's cache (compiling them once where the cache is empty,
about half a minute). Without it a fresh worker does this on its first task: the first
campaign on two fresh workers took 1.21-1.30x the local pool's time against 1.02-1.12x for
a second one on the same workers (docs/performance.md). Optional: a worker without it runs
the same tasks with the same results.
"""

from __future__ import annotations

__all__ = ["dask_setup"]


def dask_setup(worker=None) -> None:
    """Called by Dask once per worker process at its start (``worker`` is unused)."""
    from twin.sim import fast
    from twin.studies.campaign.executors import import_for_runs

    import_for_runs()
    if fast.numba_available():
        fast.warm_up(("reference",))
