"""Append one JSON line per frame to a single file: a log of metrics or detections."""

from __future__ import annotations

import json
from typing import Any, TextIO

from pydantic import Field, field_validator

from cells.sinks.paths import check_prefix
from graphkit import Cell, Input, Params
from graphkit.jsonable import to_jsonable


class JsonLinesWriter(Cell):
    """Append ``{"frame": i, "value": …}`` to ``<file>`` in the run folder, one line per
    frame, in frame order. Runs on the client under the dask scheduler (one writer for the
    file, lines in frame order); each line is flushed, so a failed run keeps its lines."""

    inputs = (Input("value", Any, "JSON-able: numbers, strings, lists, dicts, numpy "
                    "arrays (≤ 10,000 elements), descriptions and detections"),)
    placement = "client"

    class Params(Params):
        file: str = Field("log.jsonl", description="File name inside the run folder.")

        _file = field_validator("file")(classmethod(lambda cls, v: check_prefix(v)))

    def __init__(self, params: Any = None, **kwargs: Any):
        super().__init__(params, **kwargs)
        self._out: TextIO | None = None
        self._calls = 0

    def start(self) -> None:
        self._calls = 0
        path = self.context.output_path(self.params.file) if self.context else \
            self.params.file
        self._out = open(path, "w", encoding="utf-8")  # noqa: SIM115 (open for the run)

    def process(self, value: Any) -> None:
        frame = self.context.frame if self.context is not None else -1
        record = {"frame": frame if frame >= 0 else self._calls,
                  "value": to_jsonable(value, f"input 'value' of {self.node_id or 'cell'}")}
        self._out.write(json.dumps(record) + "\n")
        self._out.flush()
        self._calls += 1

    def stop(self) -> None:
        if self._out is not None:
            self._out.close()
            self._out = None

    @classmethod
    def examples(cls) -> list[tuple[dict[str, Any], dict[str, Any]]]:
        return [({}, {"value": {"F": 0.9}})]
