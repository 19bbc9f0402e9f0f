"""Cells used by CLI tests through ``module:Class`` references (with --allow-import)."""

from typing import Any

from graphkit import Cell, Input, Output, Params
from graphkit.atomic import atomic_open


class ExplodeAt(Cell):
    """Raise ZeroDivisionError when the input equals ``at``."""

    inputs = (Input("value", int, "a number"),)
    outputs = (Output("value", int, "the same number"),)

    class Params(Params):
        at: int = 2

    def process(self, value: int) -> dict[str, Any]:
        if value == self.params.at:
            return {"value": value // 0}
        return {"value": value}


class WriteLines(Cell):
    """Sink: write each value to <name>-<frame>.txt in the run folder, atomically."""

    inputs = (Input("value", Any, "what to write"),)

    class Params(Params):
        name: str = "out"

    def __init__(self, params: Any = None, **kw: Any):
        super().__init__(params, **kw)
        self.frame = 0

    def process(self, value: Any) -> None:
        path = self.context.output_path(f"{self.params.name}-{self.frame}.txt")
        with atomic_open(path, "w") as handle:
            handle.write(f"{value}\n")
        self.frame += 1


class Slow(Cell):
    """Sleep ``seconds`` per call, then pass the value on (to test Ctrl-C)."""

    inputs = (Input("value", Any, "anything"),)
    outputs = (Output("value", Any, "the same value"),)

    class Params(Params):
        seconds: float = 0.05

    def process(self, value: Any) -> dict[str, Any]:
        import time
        time.sleep(self.params.seconds)
        return {"value": value}
