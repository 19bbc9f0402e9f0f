"""Conformance checks every cell and every scheduler must pass (as sklearn's estimator_checks).

``check_cell(cls)`` asserts the contract of one cell class:

* it is introspectable without an instance (ports, params model, summary);
* it constructs with default params when every param has a default;
* its default params round-trip through YAML and validate to the same model;
* on each example (``cls.examples()``, else what a registered example provider gives, as
  the cell library's inputs recorded in its shipped graphs) it runs
  ``start/process/stop`` twice on fresh instances, returns only declared outputs, does
  not mutate its inputs, and gives the same outputs both times (``check_behaviour``);
* extra checks registered by a cell library (``register_check``) also run, for example
  "handles an empty cloud" for point-cloud cells.

:class:`SchedulerConformance` is a pytest mixin: subclass it with a ``make_scheduler``
method and the chain, diamond, 10,000-deep chain, failing cell and end-of-stream tests run
against that scheduler.
"""

from __future__ import annotations

import copy
import dataclasses
import tempfile
from collections.abc import Callable
from typing import Any

import yaml

from graphkit.cell import Cell, EndOfStream, Params, RunContext, Seekable
from graphkit.errors import CellFailure
from graphkit.graph import GraphBuilder
from graphkit.ports import Input, Output

_EXTRA_CHECKS: list[Callable[[type[Cell]], None]] = []
Example = tuple[dict[str, Any], dict[str, Any]]  # (params, inputs)
_EXAMPLE_PROVIDERS: list[Callable[[type[Cell]], list[Example]]] = []


def register_check(check: Callable[[type[Cell]], None]) -> Callable[[type[Cell]], None]:
    """Add a check that :func:`check_cell` runs on every cell (a library's own contract)."""
    _EXTRA_CHECKS.append(check)
    return check


def register_examples(provider: Callable[[type[Cell]], list[Example]]
                      ) -> Callable[[type[Cell]], list[Example]]:
    """Add a source of (params, inputs) examples for cells that give none themselves."""
    _EXAMPLE_PROVIDERS.append(provider)
    return provider


def examples_for(cls: type[Cell]) -> list[Example]:
    """``cls.examples()``, else the first registered provider's examples for ``cls``."""
    own = list(cls.examples())
    if own:
        return own
    for provider in _EXAMPLE_PROVIDERS:
        found = provider(cls)
        if found:
            return found
    return []


def check_behaviour(cls: type[Cell], params: Any, inputs: dict[str, Any]) -> None:
    """Run ``start/process/stop`` twice, each on a fresh instance and a copy of
    ``inputs``: only declared outputs, inputs left as they were, the same outputs."""
    name = cls.name
    outputs = []
    for _ in range(2):
        given = copy.deepcopy(inputs)
        before = copy.deepcopy(given)
        cell = cls(params)
        with tempfile.TemporaryDirectory() as run_dir:  # sinks write here
            cell.context = RunContext(run_dir, "check")
            cell.node_id = "example"
            cell.start()
            try:
                try:
                    out = cell.process(**given)
                except EndOfStream:
                    out = {}
            finally:
                cell.stop()
        assert _equal(given, before), f"{name}.process mutated its inputs " \
            f"{[k for k in given if not _equal(given[k], before[k])]}"
        if cls.outputs:
            assert isinstance(out, dict), f"{name}.process returned {type(out).__name__}"
            declared = {p.name for p in cls.outputs}
            assert set(out) <= declared, f"{name} returned undeclared outputs " \
                                         f"{sorted(set(out) - declared)}"
        outputs.append(out)
    differ = [k for k in outputs[0] or {} if not _equal(outputs[0][k], outputs[1].get(k))]
    assert not differ, f"{name}: two runs on the same inputs gave different {differ}"


def _needs_params(cls: type[Cell]) -> bool:
    return any(f.is_required() for f in cls.Params.model_fields.values())


def _equal(a: Any, b: Any) -> bool:
    try:
        import numpy as np
        if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
            return bool(np.array_equal(a, b, equal_nan=True))
    except ImportError:  # pragma: no cover - numpy is a dependency
        pass
    own_eq = type(a).__eq__ is not object.__eq__ and not dataclasses.is_dataclass(a)
    if own_eq and type(a) is type(b) and hasattr(a, "__dict__"):  # the type says
        return bool(a == b)
    if hasattr(a, "__dict__") and hasattr(b, "__dict__") and type(a) is type(b):
        return all(_equal(a.__dict__[k], b.__dict__.get(k)) for k in a.__dict__)
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    try:
        return bool(a == b)
    except Exception:
        return a is b


def check_cell(cls: type[Cell]) -> None:
    """Assert the cell contract for ``cls``; raises ``AssertionError`` naming what failed."""
    name = cls.name
    assert isinstance(cls.inputs, tuple) and isinstance(cls.outputs, tuple), name
    assert issubclass(cls.Params, Params) or cls.Params.model_config.get("extra") == "forbid"
    assert cls.summary(), f"{name} has no docstring summary (shown by graphkit cells)"
    for port in cls.inputs + cls.outputs:
        assert port.doc or cls.__module__.startswith("tests"), \
            f"{name}.{port.name} has no doc (say the shape, dtype and units)"
    for fname, field in cls.Params.model_fields.items():
        assert field.description, f"{name} param '{fname}' has no description"

    if not _needs_params(cls):
        instance = cls()
        dumped = yaml.safe_dump(instance.params.model_dump(mode="json"))
        again = cls.Params.model_validate(yaml.safe_load(dumped))
        assert again == instance.params, f"{name} params do not round-trip through YAML"

    for params, inputs in examples_for(cls):
        check_behaviour(cls, params, inputs)
    for check in _EXTRA_CHECKS:
        check(cls)


# -- scheduler conformance ----------------------------------------------------------------

class Source(Cell, Seekable):
    """Emit 0, 1, 2, … and end the stream after ``count`` values."""

    outputs = (Output("value", int, "the frame number"),)

    class Params(Params):
        count: int = 5

    def __init__(self, params: Any = None, **kwargs: Any):
        super().__init__(params, **kwargs)
        self.i = 0

    def process(self) -> dict[str, Any]:
        if self.i >= self.params.count:
            raise EndOfStream
        self.i += 1
        return {"value": self.i - 1}

    def frame_count(self) -> int:
        return self.params.count

    def seek(self, index: int) -> None:
        self.i = index


class AddOne(Cell):
    """x + 1."""

    inputs = (Input("x", int),)
    outputs = (Output("y", int),)

    def process(self, x: int) -> dict[str, Any]:
        return {"y": x + 1}


class Sum2(Cell):
    """a + b."""

    inputs = (Input("a", int), Input("b", int))
    outputs = (Output("y", int),)

    def process(self, a: int, b: int) -> dict[str, Any]:
        return {"y": a + b}


class FailAt(Cell):
    """Pass x on, but raise ValueError when x equals ``at``."""

    inputs = (Input("x", int),)
    outputs = (Output("y", int),)

    class Params(Params):
        at: int = 2

    def process(self, x: int) -> dict[str, Any]:
        if x == self.params.at:
            raise ValueError(f"boom at {x}")
        return {"y": x}


class Scaled(Cell):
    """Score x as metrics {'value': x * scale, 'count': 1}: an evaluation cell for tests."""

    inputs = (Input("x", int),)
    outputs = (Output("metrics", dict),)

    class Params(Params):
        scale: float = 1.0

    def process(self, x: int) -> dict[str, Any]:
        return {"metrics": {"value": x * self.params.scale, "count": 1}}


class SchedulerConformance:
    """pytest mixin: every scheduler must give these results. Define ``make_scheduler``."""

    def make_scheduler(self, **kwargs: Any) -> Any:  # pragma: no cover - overridden
        raise AssertionError("subclasses define make_scheduler")

    def _run(self, graph: Any, collect: list[str], **kwargs: Any) -> Any:
        return self.make_scheduler().run(graph, collect=collect, **kwargs)

    def test_chain(self) -> None:
        b = GraphBuilder("chain").add("src", Source, count=4)
        prev = "src.value"
        for i in range(5):
            b.add(f"a{i}", AddOne).connect(prev, f"a{i}.x")
            prev = f"a{i}.y"
        result = self._run(b.build(), [prev])
        assert result.collected[prev] == [5, 6, 7, 8]
        assert result.stopped_by == "end-of-stream"

    def test_diamond(self) -> None:
        b = (GraphBuilder("diamond").add("src", Source, count=3)
             .add("left", AddOne).add("right", AddOne).add("join", Sum2)
             .connect("src.value", "left.x", "right.x")
             .connect("left.y", "join.a").connect("right.y", "join.b"))
        result = self._run(b.build(), ["join.y"])
        assert result.collected["join.y"] == [2, 4, 6]

    def test_deep_chain(self) -> None:  # recursion anywhere would overflow here
        depth = 10_000
        b = GraphBuilder("deep").add("src", Source, count=2)
        prev = "src.value"
        for i in range(depth):
            b.add(f"n{i}", AddOne).connect(prev, f"n{i}.x")
            prev = f"n{i}.y"
        result = self._run(b.build(), [prev])
        assert result.collected[prev] == [depth, depth + 1]

    def test_failing_cell_stops_with_cell_and_frame(self) -> None:
        import pytest
        b = (GraphBuilder("fail").add("src", Source, count=5).add("bad", FailAt, at=2)
             .connect("src.value", "bad.x"))
        with pytest.raises(CellFailure, match=r"cell 'bad' \(FailAt\) failed in frame 2"
                           r".*boom at 2") as info:
            self._run(b.build(), ["bad.y"])
        assert info.value.frame == 2
        assert isinstance(info.value.__cause__, ValueError)
        assert info.value.result.collected["bad.y"] == [0, 1]  # earlier frames were kept

    def test_failing_cell_skipped_on_request(self) -> None:
        b = (GraphBuilder("fail").add("src", Source, count=4).add("bad", FailAt, at=1)
             .connect("src.value", "bad.x"))
        result = self.make_scheduler(on_error="skip").run(b.build(), collect=["bad.y"])
        assert [v for v in result.collected["bad.y"] if isinstance(v, int)] == [0, 2, 3]
        assert len(result.failures) == 1 and result.failures[0].frame == 1

    def test_end_of_stream(self) -> None:
        b = (GraphBuilder("eos").add("src", Source, count=3).add("a", AddOne)
             .connect("src.value", "a.x"))
        result = self._run(b.build(), ["a.y"], frames=100)
        assert result.iterations == 3 and result.stopped_by == "end-of-stream"
        result = self._run(b.build(), ["a.y"], frames=2)
        assert result.iterations == 2 and result.stopped_by == "frames"
