"""Taps record an edge's values by type; replay feeds them back and reruns only what is
downstream."""

import json

import numpy as np
import pytest

from graphkit import Cell, GraphBuilder, Input, Output
from graphkit.cell import RunContext
from graphkit.errors import GraphCheckError, GraphkitError
from graphkit.schedulers import SequentialScheduler, ThreadedScheduler
from graphkit.taps import TapRecorder, replay_graph
from graphkit.testing import AddOne, Source


class Square(Cell):
    """x squared as a 2×2 array."""

    inputs = (Input("x", int),)
    outputs = (Output("y", np.ndarray),)

    def process(self, x):
        return {"y": np.full((2, 2), x * x)}


class Total(Cell):
    """Sum of an array."""

    inputs = (Input("a", np.ndarray),)
    outputs = (Output("total", int),)

    def process(self, a):
        return {"total": int(a.sum())}


def _graph(count=6):
    return (GraphBuilder("taps").add("src", Source, count=count).add("one", AddOne)
            .add("sq", Square).add("sum", Total, discard=["total"])
            .connect("src.value", "one.x").connect("one.y", "sq.x")
            .connect("sq.y", "sum.a").build())


@pytest.mark.parametrize("scheduler", [SequentialScheduler, ThreadedScheduler])
def test_taps_write_files_by_type_every_nth_frame(tmp_path, scheduler):
    graph = _graph()
    recorder = TapRecorder(graph, ["one.y", "sq.y"], tmp_path / "taps", every=2)
    scheduler(observers=[recorder]).run(graph, context=RunContext(tmp_path))
    manifest = json.loads((tmp_path / "taps" / "sq.y" / "manifest.json").read_text())
    assert manifest["type"] == "numpy.ndarray" and manifest["frames"] == [0, 2, 4]
    assert np.load(tmp_path / "taps" / "sq.y" / "frame_000002.npy").tolist() == [[9, 9],
                                                                                 [9, 9]]
    assert json.loads((tmp_path / "taps" / "one.y" / "frame_000004.json").read_text()) == 5


def test_replay_reruns_only_the_downstream_part(tmp_path):
    graph = _graph()
    recorder = TapRecorder(graph, ["sq.y"], tmp_path / "taps")
    full = SequentialScheduler(observers=[recorder]).run(
        graph, context=RunContext(tmp_path), collect=["sum.total"])
    replayed = replay_graph(graph, {"sq.y": tmp_path / "taps" / "sq.y"})
    assert set(replayed.nodes) == {"replay_sq_y", "sum"}  # src, one, sq do not rerun
    again = SequentialScheduler().run(replayed, collect=["sum.total"])
    assert again.collected["sum.total"] == full.collected["sum.total"] == [
        4 * (i + 1) ** 2 for i in range(6)]


def test_replay_that_leaves_a_source_connected_is_refused(tmp_path):
    graph = (GraphBuilder("two").add("src", Source).add("one", AddOne).add("sq", Square)
             .add("sum", Total, discard=["total"]).add("two", AddOne, discard=["y"])
             .connect("src.value", "one.x", "two.x").connect("one.y", "sq.x")
             .connect("sq.y", "sum.a").build())
    recorder = TapRecorder(graph, ["sq.y"], tmp_path / "taps")
    SequentialScheduler(observers=[recorder]).run(graph)
    with pytest.raises(GraphCheckError, match=r"cell 'src' would still run .*src\.value"):
        replay_graph(graph, {"sq.y": tmp_path / "taps" / "sq.y"})


def test_bad_taps_are_named(tmp_path):
    graph = _graph()
    with pytest.raises(GraphkitError, match=r"no output 'sq.z'; did you mean 'sq.y'"):
        TapRecorder(graph, ["sq.z"], tmp_path)
    with pytest.raises(GraphkitError, match="no manifest.json"):
        replay_graph(graph, {"sq.y": tmp_path})
