"""The cell contract: declared ports, a strict pydantic ``Params`` model, a three-step lifecycle.

A cell is a class. Its ``inputs`` and ``outputs`` are tuples of :class:`~graphkit.ports.Port`
and its parameters a pydantic model named ``Params``, all readable without creating an
instance, so graphs can be checked and documented before anything runs. An instance is made
from validated params (the constructor does no I/O); ``start()`` acquires resources,
``process(**inputs)`` runs once per iteration and returns a dict of outputs, ``stop()``
releases. Control flow uses two signals, as ecto's return codes did: a source raises
:class:`EndOfStream`; any cell may raise :class:`SkipIteration` to drop the current frame.

Example
-------
>>> from graphkit import Cell, Input, Output, Params
>>> class Scale(Cell):
...     '''Multiply a number by a constant factor.'''
...     inputs = (Input("x", float, "value to scale"),)
...     outputs = (Output("y", float, "x times factor"),)
...     class Params(Params):
...         factor: float = 2.0
...     def process(self, x):
...         return {"y": x * self.params.factor}
>>> Scale(factor=3).process(x=2.0)
{'y': 6.0}
"""

from __future__ import annotations

import abc
import inspect
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import pydantic

from graphkit.errors import CellDefinitionError, UsageError
from graphkit.ports import Port
from graphkit.timing import LiveStats


class Params(pydantic.BaseModel):
    """Base of every cell's parameter model: unknown keys are errors, values are frozen."""

    model_config = pydantic.ConfigDict(extra="forbid", frozen=True)

    @classmethod
    def inapplicable(cls, values: Mapping[str, Any]) -> dict[str, tuple[str, str]]:
        """The params given in ``values`` that do not apply with the others, as name →
        (why, the param that decides): a model whose params depend on a mode (a source's
        ``backend``) says so here, and graph loading refuses them with their location
        (or drops those of the file when ``--set`` changed the mode). Nothing by default."""
        return {}

    @pydantic.model_validator(mode="after")
    def _applicable(self) -> Params:
        wrong = type(self).inapplicable({k: getattr(self, k) for k in self.model_fields_set})
        if wrong:
            raise ValueError("; ".join(f"param '{name}' {why}"
                                       for name, (why, _) in wrong.items()))
        return self


class Signal(Exception):
    """Base of the control-flow signals a cell may raise from ``process``."""


class EndOfStream(Signal):
    """Raised by a source when it has no more frames; the run ends after this iteration."""


class SkipIteration(Signal):
    """Raised by any cell to drop the rest of the current iteration and go to the next."""


class Interrupted(Signal):
    """Raised by a source that was waiting for data when the run was asked to stop
    (:attr:`RunContext.stop_requested`): the run ends as a Ctrl-C ends it."""


class Seekable(abc.ABC):
    """A source that can address its frames by index, so a scheduler may spread frames
    over workers (the Dask scheduler seeks each worker's copy to its frame). Mix it into
    a source cell and define both methods (a cell that does not cannot be created); both
    are called after ``start()``."""

    @abc.abstractmethod
    def frame_count(self) -> int | None:
        """Frames the source will give; None when endless or unknown (then the scheduler
        streams the frames in order instead)."""

    @abc.abstractmethod
    def seek(self, index: int) -> None:
        """Make the next ``process`` give frame ``index``."""


class RunContext:
    """What a running cell may know about its run: the output folder and the graph name.

    ``output_path(name)`` resolves a sink's file name inside the output folder and refuses
    paths that escape it (``../x``), unless absolute paths were explicitly allowed.
    """

    MAX_WARNINGS = 1000  # distinct (cell, message) pairs kept; repeats are counted

    def __init__(self, out_dir: Path | str, graph_name: str = "graph",
                 allow_outside: bool = False):
        self.out_dir = Path(out_dir)
        self.graph_name = graph_name
        self.allow_outside = allow_outside
        self._local = threading.local()  # the frame each scheduler thread works on
        self.warnings: dict[tuple[str, str], list[int]] = {}  # -> [count, first frame]
        self.live = False  # sources feed frames as a sensor does (graphkit run --live)
        self.live_stats = LiveStats()
        self._stop_flag: Any = None

    @property
    def stop_requested(self) -> bool:
        """Whether the run was asked to stop (Ctrl-C): a source blocked waiting for data
        checks it and raises :class:`Interrupted`."""
        return bool(self._stop_flag is not None and self._stop_flag.requested)

    def attach_stop_flag(self, flag: Any) -> None:
        """Called by the scheduler with the flag its Ctrl-C handler sets."""
        if self._stop_flag is not None and self._stop_flag.requested:
            flag.requested = True  # asked before the run started
        self._stop_flag = flag

    def request_stop(self) -> None:
        """Stop the run as Ctrl-C does, from another thread (a program embedding a live
        graph): after the current cell; a source waiting for data stops waiting."""
        if self._stop_flag is None:
            from types import SimpleNamespace
            self._stop_flag = SimpleNamespace(requested=True)
        self._stop_flag.requested = True

    @property
    def frame_origin_ns(self) -> int | None:
        """When the data of the calling thread's frame was produced (wall clock ns, set
        by a live source), for the end-to-end latency; None when unknown."""
        return getattr(self._local, "origin", None)

    @frame_origin_ns.setter
    def frame_origin_ns(self, value: int | None) -> None:
        self._local.origin = value

    @property
    def frame(self) -> int:
        """The iteration being run by the calling thread (set by the scheduler); -1
        outside a run."""
        return getattr(self._local, "frame", -1)

    @frame.setter
    def frame(self, value: int) -> None:
        self._local.frame = value

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_local"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._local = threading.local()

    def warn(self, cell_id: str, message: str) -> None:
        """Record a cell's warning for this frame (repeats are counted, memory bounded)."""
        entry = self.warnings.get((cell_id, message))
        if entry is not None:
            entry[0] += 1
        elif len(self.warnings) < self.MAX_WARNINGS:
            self.warnings[(cell_id, message)] = [1, self.frame]

    def warning_lines(self) -> list[str]:
        """One line per distinct warning: cell, message, first frame and count."""
        return [f"cell '{cell}': {msg} (frame {first}" +
                (f", {count} frames)" if count > 1 else ")")
                for (cell, msg), (count, first) in self.warnings.items()]

    def output_path(self, name: str | Path) -> Path:
        path = Path(name)
        if path.is_absolute():
            if not self.allow_outside:
                raise UsageError(f"output path '{name}' is absolute; sinks write inside the "
                                 f"run folder '{self.out_dir}' unless absolute paths are "
                                 "allowed (--allow-absolute-paths)")
            return path
        resolved = (self.out_dir / path).resolve()
        root = self.out_dir.resolve()
        if not self.allow_outside and root != resolved and root not in resolved.parents:
            raise UsageError(f"output path '{name}' escapes the run folder '{self.out_dir}'")
        resolved.parent.mkdir(parents=True, exist_ok=True)
        return resolved


def _check_ports(cls_name: str, ports: Any, kind: str) -> tuple[Port, ...]:
    if not isinstance(ports, tuple | list):
        raise CellDefinitionError(f"{cls_name}.{kind} must be a tuple of Port; got "
                                  f"{type(ports).__name__}")
    seen: set[str] = set()
    for port in ports:
        if not isinstance(port, Port):
            raise CellDefinitionError(f"{cls_name}.{kind} holds {port!r}, not a Port "
                                      f"(declare it with Input(...) / Output(...))")
        if not port.name.isidentifier():
            raise CellDefinitionError(f"{cls_name}: port name '{port.name}' is not an identifier")
        if port.name in seen:
            raise CellDefinitionError(f"{cls_name}: {kind[:-1]} port '{port.name}' declared twice")
        seen.add(port.name)
    return tuple(ports)


class Cell:
    """Base class of every cell. Subclasses declare ``inputs``, ``outputs``, ``Params``.

    Class attributes
    ----------------
    inputs, outputs : tuple[Port, ...]
        Declared with :func:`~graphkit.Input` and :func:`~graphkit.Output`.
    Params : type[graphkit.Params]
        The parameter model; must forbid extra keys (inherit from :class:`graphkit.Params`).
    name : str
        Registry name; defaults to the class name.
    """

    inputs: ClassVar[tuple[Port, ...]] = ()
    outputs: ClassVar[tuple[Port, ...]] = ()
    Params: ClassVar[type[pydantic.BaseModel]] = Params
    name: ClassVar[str] = "Cell"
    abstract: ClassVar[bool] = False  # a base for other cells, not registered itself
    #: Where a distributed scheduler runs the cell: "worker" (with the frames; sinks write
    #: into the shared output folder) or "client" (in frame order on the machine that
    #: started the run: console output, one file appended frame after frame). Only sinks
    #: (cells without outputs) may run on the client.
    placement: ClassVar[str] = "worker"
    #: The cell carries state from one frame to the next (a map, a tracker): it needs all
    #: frames, in order, on one instance. Schedulers that split frames refuse it.
    sequential: ClassVar[bool] = False

    @classmethod
    def keeps_state(cls, params: pydantic.BaseModel) -> bool:
        """Whether a cell with these params carries state across frames (``sequential``;
        a cell whose state is optional says so per params)."""
        return cls.sequential

    context: RunContext | None = None
    node_id: str = ""  # the cell's id in the running graph, set by the scheduler

    def __init_subclass__(cls, **kwargs: Any):
        super().__init_subclass__(**kwargs)
        if "name" not in cls.__dict__:
            cls.name = cls.__name__
        cls.abstract = bool(cls.__dict__.get("abstract", False))
        cls.inputs = _check_ports(cls.__name__, cls.inputs, "inputs")
        cls.outputs = _check_ports(cls.__name__, cls.outputs, "outputs")
        if cls.placement not in ("worker", "client"):
            raise CellDefinitionError(f"{cls.__name__}.placement must be 'worker' or "
                                      f"'client'; got {cls.placement!r}")
        if cls.placement == "client" and cls.outputs:
            raise CellDefinitionError(f"{cls.__name__}: only sinks (no outputs) may have "
                                      "placement 'client'")
        params = cls.Params
        if not (isinstance(params, type) and issubclass(params, pydantic.BaseModel)):
            raise CellDefinitionError(f"{cls.__name__}.Params must be a pydantic model")
        if params.model_config.get("extra") != "forbid":
            raise CellDefinitionError(f"{cls.__name__}.Params must forbid unknown keys: "
                                      "inherit from graphkit.Params")
        _check_process_signature(cls)

    def __init__(self, params: pydantic.BaseModel | Mapping[str, Any] | None = None,
                 **kwargs: Any):
        if isinstance(params, self.Params):
            if kwargs:
                params = params.model_copy(update=kwargs)
                params = self.Params.model_validate(params.model_dump())
        else:
            merged = dict(params or {})
            merged.update(kwargs)
            params = self.Params.model_validate(merged)
        self.params = params

    # -- lifecycle ------------------------------------------------------------------------
    def start(self) -> None:
        """Acquire resources (open files, devices). Called once before the first frame."""

    def process(self, **inputs: Any) -> Mapping[str, Any] | None:
        """Compute outputs from inputs for one iteration.

        Return a dict keyed by output name. An output left out of the dict is *absent* for
        this iteration: cells whose required inputs it feeds are not run.
        """
        return None

    def stop(self) -> None:
        """Release resources. Called once at the end of a run, also after a failure."""

    def warn(self, message: str) -> None:
        """Report something the user should know about this frame (an empty result, a
        fallback taken); the run goes on and the warning is summarized at the end."""
        if self.context is not None:
            self.context.warn(self.node_id or type(self).name, message)
        else:
            import warnings
            warnings.warn(f"{type(self).name}: {message}", stacklevel=2)

    # -- introspection --------------------------------------------------------------------
    @classmethod
    def summary(cls) -> str:
        """The first line of the class docstring."""
        doc = inspect.getdoc(cls) or ""
        return doc.strip().splitlines()[0] if doc.strip() else ""

    @classmethod
    def input_port(cls, name: str) -> Port | None:
        return next((p for p in cls.inputs if p.name == name), None)

    @classmethod
    def output_port(cls, name: str) -> Port | None:
        return next((p for p in cls.outputs if p.name == name), None)

    @classmethod
    def examples(cls) -> list[tuple[dict[str, Any], dict[str, Any]]]:
        """(params, inputs) pairs the conformance suite runs ``process`` on. Override."""
        return []

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params!r})"


def _check_process_signature(cls: type[Cell]) -> None:
    """Make sure ``process`` accepts exactly the declared inputs as keywords."""
    if "process" not in cls.__dict__:
        return
    sig = inspect.signature(cls.process)
    params = list(sig.parameters.values())[1:]
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return
    names = {p.name for p in params
             if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
    declared = {p.name for p in cls.inputs}
    if names != declared:
        raise CellDefinitionError(
            f"{cls.__name__}.process takes {sorted(names)} but the declared inputs are "
            f"{sorted(declared)}; make them agree")
