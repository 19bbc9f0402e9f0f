"""Schedulers: each runs a checked :class:`~graphkit.graph.Graph` and gives the same results."""

from graphkit.schedulers.plan import ABSENT, Plan, compile_plan
from graphkit.schedulers.sequential import RunResult, SequentialScheduler
from graphkit.schedulers.threaded import ThreadedScheduler

SCHEDULERS = {"sequential": SequentialScheduler, "threaded": ThreadedScheduler}


__all__ = ["ABSENT", "SCHEDULERS", "Plan", "RunResult", "SequentialScheduler",
           "ThreadedScheduler", "compile_plan"]
