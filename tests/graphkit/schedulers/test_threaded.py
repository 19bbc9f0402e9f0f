"""The threaded scheduler: the conformance suite, equality with the sequential scheduler on
random DAGs, pipelining, back-pressure policies."""

import threading
import time

import pytest
from hypothesis import given, settings

from graphkit import Cell, GraphBuilder, Input, Output, Params
from graphkit.errors import GraphkitError
from graphkit.schedulers import SequentialScheduler
from graphkit.schedulers.threaded import ThreadedScheduler
from graphkit.testing import AddOne, SchedulerConformance, Source, Sum2
from tests.graphkit.schedulers.test_sequential import Lit, Mul2, random_dag


class TestConformance(SchedulerConformance):
    def make_scheduler(self, **kwargs):
        return ThreadedScheduler(threads=3, **kwargs)


def _build_random(nodes, count):
    b = GraphBuilder("random").add("src", Source, count=count)
    for i, (kind, arg) in enumerate(nodes):
        nid = f"n{i}"
        if kind == "lit":  # a value that changes per frame: the literal plus the frame
            b.add(f"{nid}_c", Lit, discard=["y"], v=arg).add(nid, Sum2, discard=["y"])
            b.connect("src.value", f"{nid}.a").connect(f"{nid}_c.y", f"{nid}.b")
        elif kind == "add1":
            b.add(nid, AddOne, discard=["y"]).connect(f"n{arg}.y", f"{nid}.x")
        else:
            b.add(nid, Sum2 if kind == "sum" else Mul2, discard=["y"])
            b.connect(f"n{arg[0]}.y", f"{nid}.a").connect(f"n{arg[1]}.y", f"{nid}.b")
    return b.build()


@settings(max_examples=40, deadline=None)
@given(random_dag())
def test_random_dags_give_the_sequential_outputs(nodes):
    graph = _build_random(nodes, 5)
    names = [f"n{i}.y" for i in range(len(nodes))]
    seq = SequentialScheduler().run(graph, collect=names)
    thr = ThreadedScheduler(threads=3, queue_size=1).run(graph, collect=names)
    assert thr.collected == seq.collected
    assert thr.iterations == seq.iterations == 5 and thr.stopped_by == "end-of-stream"


class Sleep(Cell):
    """Pass x on after sleeping ``ms`` milliseconds (sleep releases the GIL); records when
    each frame was worked on."""

    inputs = (Input("x", int),)
    outputs = (Output("y", int),)

    class Params(Params):
        ms: float = 20.0

    def start(self):
        self.spans = {}

    def process(self, x):
        t0 = time.perf_counter()
        time.sleep(self.params.ms / 1000)
        self.spans[x] = (t0, time.perf_counter())
        return {"y": x}


def test_frames_are_pipelined_through_a_chain():
    b = (GraphBuilder().add("src", Source, count=10).add("a", Sleep).add("b", Sleep)
         .connect("src.value", "a.x").connect("a.y", "b.x"))
    a, bb = Sleep(), Sleep()
    result = ThreadedScheduler(threads=3).run(b.build(), collect=["b.y"],
                                              cells={"a": a, "b": bb})
    assert result.collected["b.y"] == list(range(10))
    # 'a' works on frame f + 1 while 'b' works on frame f: their spans overlap
    overlapping = sum(1 for f in range(9)
                      if a.spans[f + 1][0] < bb.spans[f][1] and bb.spans[f][0] < a.spans[f + 1][1])
    assert overlapping >= 5


class Slow(Cell):
    """Record the frames it saw; slow."""

    inputs = (Input("x", int),)
    seen: list

    def start(self):
        self.seen = []

    def process(self, x):
        time.sleep(0.01)
        self.seen.append(x)


def test_drop_oldest_keeps_a_slow_viewer_from_holding_up_the_rest():
    b = (GraphBuilder().add("src", Source, count=40).add("fast", AddOne)
         .add("viewer", Slow).connect("src.value", "fast.x", "viewer.x"))
    graph = b.build()
    viewer = Slow()
    result = ThreadedScheduler(threads=2, queue_size=2,
                               policies={"viewer.x": "drop-oldest"}).run(
        graph, collect=["fast.y"], cells={"viewer": viewer})
    assert result.iterations == 40
    assert viewer.seen == sorted(viewer.seen) and len(viewer.seen) < 40
    assert any("dropped" in w and "viewer.x" in w for w in result.warnings)
    # the frames the viewer dropped are reported skipped; the others are complete
    assert result.skipped == 40 - len(viewer.seen)


def test_block_policy_bounds_what_waits_in_a_queue():
    peak = {"n": 0}
    lock = threading.Lock()
    live = {"n": 0}

    class Counting(Cell):
        """Count values alive between source and consumer."""

        outputs = (Output("value", int),)

        def start(self):
            self.i = 0

        def process(self):
            if self.i >= 30:
                from graphkit.cell import EndOfStream
                raise EndOfStream
            self.i += 1
            with lock:
                live["n"] += 1
                peak["n"] = max(peak["n"], live["n"])
            return {"value": self.i}

    class Consume(Cell):
        """Slowly consume."""

        inputs = (Input("x", int),)

        def process(self, x):
            time.sleep(0.005)
            with lock:
                live["n"] -= 1

    g = (GraphBuilder().add("src", Counting).add("c", Consume)
         .connect("src.value", "c.x").build())
    ThreadedScheduler(threads=2, queue_size=3).run(g)
    assert peak["n"] <= 3 + 2  # the queue, the one being consumed, the one being made


def test_bad_policies_are_refused():
    g = (GraphBuilder().add("src", Source).add("a", AddOne).connect("src.value", "a.x")
         .build())
    with pytest.raises(GraphkitError, match="must be one of block, drop-oldest"):
        ThreadedScheduler(policies={"a.x": "newest"})
    with pytest.raises(GraphkitError, match="no connection ends at that input"):
        ThreadedScheduler(policies={"a.nope": "block"}).run(g)
