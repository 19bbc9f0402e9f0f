"""Built-in cells that know nothing about point clouds: constants, control flow, printing."""

from __future__ import annotations

import sys
from typing import Any

from pydantic import Field, field_validator

from graphkit.cell import Cell, EndOfStream, Params
from graphkit.ports import Input, Output


class Constant(Cell):
    """Emit the same value every iteration."""

    outputs = (Output("value", Any, "the configured value"),)

    class Params(Params):
        value: Any = Field(None, description="The value to emit (any YAML value).")

    def process(self) -> dict[str, Any]:
        return {"value": self.params.value}

    @classmethod
    def examples(cls) -> list[tuple[dict[str, Any], dict[str, Any]]]:
        return [({"value": [1, 2]}, {})]


class Counter(Cell):
    """Emit start, start+step, … and end the stream before reaching ``stop`` (if given)."""

    outputs = (Output("count", int, "the current count"),)

    class Params(Params):
        start: int = Field(0, description="First value.")
        stop: int | None = Field(None, description="End the stream before this value "
                                 "(never, if null).")
        step: int = Field(1, description="Increment; must not be 0.")

        @field_validator("step")
        @classmethod
        def _nonzero(cls, step: int) -> int:
            if step == 0:
                raise ValueError("must not be 0")
            return step

    def __init__(self, params: Any = None, **kwargs: Any):
        super().__init__(params, **kwargs)
        self._next = self.params.start

    def start(self) -> None:
        self._next = self.params.start

    def process(self) -> dict[str, Any]:
        value, stop, step = self._next, self.params.stop, self.params.step
        if stop is not None and (value >= stop if step > 0 else value <= stop):
            raise EndOfStream
        self._next = value + step
        return {"count": value}

    @classmethod
    def examples(cls) -> list[tuple[dict[str, Any], dict[str, Any]]]:
        return [({"start": 3, "stop": 10}, {})]


class Passthrough(Cell):
    """Forward the input unchanged (by reference): a named junction in a graph."""

    inputs = (Input("value", Any, "anything"),)
    outputs = (Output("value", Any, "the same object"),)

    def process(self, value: Any) -> dict[str, Any]:
        return {"value": value}

    @classmethod
    def examples(cls) -> list[tuple[dict[str, Any], dict[str, Any]]]:
        return [({}, {"value": [1, 2, 3]})]


class Gate(Cell):
    """Pass ``value`` on only when ``open`` is true; otherwise the branch behind is not run."""

    inputs = (Input("value", Any, "what to pass"),
              Input("open", bool, "true lets the value through"))
    outputs = (Output("value", Any, "the value, absent while the gate is closed"),)

    class Params(Params):
        invert: bool = Field(False, description="Pass when 'open' is false instead.")

    def process(self, value: Any, open: bool) -> dict[str, Any]:
        return {"value": value} if bool(open) != self.params.invert else {}

    @classmethod
    def examples(cls) -> list[tuple[dict[str, Any], dict[str, Any]]]:
        return [({}, {"value": 1, "open": True}), ({"invert": True}, {"value": 1, "open": True})]


class EveryN(Cell):
    """Pass ``value`` on every ``n``-th iteration (the first one included)."""

    inputs = (Input("value", Any, "what to pass"),)
    outputs = (Output("value", Any, "the value on iterations 0, n, 2n, …; absent otherwise"),)

    class Params(Params):
        n: int = Field(1, ge=1, description="Period in iterations.")
        offset: int = Field(0, ge=0, description="First iteration that passes.")

    def __init__(self, params: Any = None, **kwargs: Any):
        super().__init__(params, **kwargs)
        self._seen = 0

    def start(self) -> None:
        self._seen = 0

    def process(self, value: Any) -> dict[str, Any]:
        i = self._seen
        self._seen += 1
        if i >= self.params.offset and (i - self.params.offset) % self.params.n == 0:
            return {"value": value}
        return {}

    @classmethod
    def examples(cls) -> list[tuple[dict[str, Any], dict[str, Any]]]:
        return [({"n": 2}, {"value": "x"})]


class Print(Cell):
    """Print the input to standard output, formatted with ``format`` (``{value}``)."""

    inputs = (Input("value", Any, "what to print"),)
    placement = "client"  # prints on the console of whoever started the run

    class Params(Params):
        format: str = Field("{value}", description="Python format string; fields "
                            "{value} and {frame}.")

        @field_validator("format")
        @classmethod
        def _formattable(cls, fmt: str) -> str:
            try:
                fmt.format(value=0, frame=0)
            except Exception as err:  # any error of str.format means a bad string
                raise ValueError(f"is not a format string with fields {{value}} and "
                                 f"{{frame}} ({type(err).__name__}: {err})") from err
            return fmt

    def __init__(self, params: Any = None, **kwargs: Any):
        super().__init__(params, **kwargs)
        self._calls = 0

    def start(self) -> None:
        self._calls = 0

    def process(self, value: Any) -> None:
        frame = self.context.frame if self.context is not None else -1
        frame = frame if frame >= 0 else self._calls
        sys.stdout.write(self.params.format.format(value=value, frame=frame) + "\n")
        self._calls += 1

    @classmethod
    def examples(cls) -> list[tuple[dict[str, Any], dict[str, Any]]]:
        return [({"format": "got {value}"}, {"value": 3})]
