"""Schedulers: each runs a checked :class:`~graphkit.graph.Graph` and gives the same results."""

from graphkit.schedulers.plan import ABSENT, Plan, compile_plan
from graphkit.schedulers.sequential import RunResult, SequentialScheduler

SCHEDULERS = {"sequential": SequentialScheduler}


__all__ = ["ABSENT", "SCHEDULERS", "Plan", "RunResult", "SequentialScheduler", "compile_plan"]
