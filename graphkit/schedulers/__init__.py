"""Schedulers: each runs a checked :class:`~graphkit.graph.Graph` and gives the same results."""

from graphkit.schedulers.plan import ABSENT, Plan, compile_plan
from graphkit.schedulers.sequential import RunResult, SequentialScheduler

SCHEDULERS = {"sequential": SequentialScheduler}


def get_scheduler(name: str, **kwargs):  # noqa: ANN001, ANN201 - thin factory
    """A scheduler by name: 'sequential' or 'dask' (imported only when asked for)."""
    if name == "dask":
        from graphkit.schedulers.dask_scheduler import DaskScheduler
        return DaskScheduler(**kwargs)
    if name == "sequential":
        kwargs.pop("workers", None)
        kwargs.pop("address", None)
        return SequentialScheduler(**kwargs)
    raise ValueError(f"unknown scheduler '{name}'; schedulers: sequential, dask")

__all__ = ["ABSENT", "SCHEDULERS", "Plan", "RunResult", "SequentialScheduler", "compile_plan"]
