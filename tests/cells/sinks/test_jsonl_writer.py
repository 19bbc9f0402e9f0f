"""JsonLinesWriter: one JSON line per frame, numpy and descriptions converted, clear errors."""

import json

import numpy as np
import pytest

from cells.sinks.jsonl_writer import JsonLinesWriter
from graphkit import GraphBuilder
from graphkit.cell import RunContext
from graphkit.jsonable import to_jsonable
from graphkit.schedulers import SequentialScheduler
from graphkit.testing import AddOne, Source


def test_lines_are_numbered_by_frame(tmp_path):
    graph = (GraphBuilder().add("src", Source, count=4).add("a", AddOne)
             .add("log", JsonLinesWriter, file="sub/metrics.jsonl")
             .connect("src.value", "a.x").connect("a.y", "log.value").build())
    SequentialScheduler().run(graph, context=RunContext(tmp_path))
    lines = (tmp_path / "sub" / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(x) for x in lines] == [{"frame": i, "value": i + 1} for i in range(4)]


def test_numpy_values_and_nan_become_json():
    value = {"F": np.float32(0.5), "n": np.int64(3), "pose": np.eye(2), "bad": float("nan")}
    assert to_jsonable(value) == {"F": 0.5, "n": 3, "pose": [[1.0, 0.0], [0.0, 1.0]],
                                  "bad": None}


def test_unwritable_values_are_named():
    with pytest.raises(TypeError, match=r"value\.x\[1\]: cannot write a set as JSON"):
        to_jsonable({"x": [1, {2}]})


def test_file_must_stay_in_the_run_folder():
    with pytest.raises(ValueError, match="inside the run folder"):
        JsonLinesWriter(file="../escape.jsonl")
