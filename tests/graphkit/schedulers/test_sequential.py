"""The sequential scheduler: conformance suite, absence, signals, failures, timing."""

from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graphkit import Cell, CellFailure, GraphBuilder, Input, Output, Params, SkipIteration
from graphkit.builtins import Constant, EveryN, Gate
from graphkit.schedulers import ABSENT, SequentialScheduler
from graphkit.testing import AddOne, SchedulerConformance, Source, Sum2


class TestSequentialConformance(SchedulerConformance):
    def make_scheduler(self, **kwargs):
        return SequentialScheduler(**kwargs)


class Lifecycle(Cell):
    """Record lifecycle calls in a shared list."""

    inputs = (Input("x", int),)
    outputs = (Output("y", int),)

    class Params(Params):
        fail_start: bool = False

    log: list[str] = []

    def start(self):
        Lifecycle.log.append("start")
        if self.params.fail_start:
            raise OSError("device busy")

    def process(self, x):
        Lifecycle.log.append(f"process {x}")
        return {"y": x}

    def stop(self):
        Lifecycle.log.append("stop")


def test_lifecycle_start_process_stop_in_order():
    Lifecycle.log = []
    g = GraphBuilder().add("s", Source, count=2).add("l", Lifecycle).connect("s.value", "l.x")
    SequentialScheduler().run(g.build())
    assert Lifecycle.log == ["start", "process 0", "process 1", "stop"]


def test_start_failure_names_cell_and_stops_started_cells():
    Lifecycle.log = []
    g = (GraphBuilder().add("s", Source).add("ok", Lifecycle).add("bad", Lifecycle,
                                                                   fail_start=True)
         .connect("s.value", "ok.x", "bad.x"))
    with pytest.raises(CellFailure, match=r"cell 'bad' \(Lifecycle\) failed in start: "
                                          r"OSError: device busy"):
        SequentialScheduler().run(g.build())
    assert Lifecycle.log == ["start", "start", "stop"]  # 'ok' was stopped


def test_stop_runs_after_a_failing_frame():
    Lifecycle.log = []

    class Boom(Cell):
        """Fail always."""
        inputs = (Input("x", int),)

        def process(self, x):
            raise RuntimeError("nope")

    g = (GraphBuilder().add("s", Source).add("l", Lifecycle).add("b", Boom)
         .connect("s.value", "l.x").connect("l.y", "b.x"))
    with pytest.raises(CellFailure, match=r"inputs: x=0"):
        SequentialScheduler().run(g.build())
    assert Lifecycle.log[-1] == "stop"


def test_closed_gate_keeps_the_branch_from_running():
    g = (GraphBuilder().add("s", Source, count=3).add("yes", Constant, value=True)
         .add("no", Constant, value=False).add("open", Gate).add("shut", Gate)
         .add("a", AddOne).add("b", AddOne)
         .connect("s.value", "open.value", "shut.value")
         .connect("yes.value", "open.open").connect("no.value", "shut.open")
         .connect("open.value", "a.x").connect("shut.value", "b.x"))
    result = SequentialScheduler().run(g.build(), collect=["a.y", "b.y"])
    assert result.collected["a.y"] == [1, 2, 3]
    assert result.collected["b.y"] == [ABSENT] * 3
    assert result.stats.cells["b"].calls == 0


def test_every_n_runs_downstream_on_every_nth_frame():
    g = (GraphBuilder().add("s", Source, count=7).add("e", EveryN, n=3).add("a", AddOne)
         .connect("s.value", "e.value").connect("e.value", "a.x"))
    result = SequentialScheduler().run(g.build(), collect=["a.y"])
    assert [v for v in result.collected["a.y"] if v is not ABSENT] == [1, 4, 7]


class OptionalIn(Cell):
    """x plus an optional offset."""

    inputs = (Input("x", int), Input("offset", int, default=100))
    outputs = (Output("y", int),)

    def process(self, x, offset):
        return {"y": x + offset}


def test_unconnected_optional_input_gets_its_default():
    g = GraphBuilder().add("s", Source, count=2).add("o", OptionalIn).connect("s.value", "o.x")
    assert SequentialScheduler().run(g.build(), collect=["o.y"]).collected["o.y"] == [100, 101]


def test_absent_optional_input_gets_its_default():
    g = (GraphBuilder().add("s", Source, count=4).add("e", EveryN, n=2).add("o", OptionalIn)
         .connect("s.value", "o.x", "e.value").connect("e.value", "o.offset"))
    out = SequentialScheduler().run(g.build(), collect=["o.y"]).collected["o.y"]
    assert out == [0, 101, 4, 103]


class SkipOdd(Cell):
    """Skip the rest of odd iterations."""

    inputs = (Input("x", int),)
    outputs = (Output("y", int),)

    def process(self, x):
        if x % 2:
            raise SkipIteration
        return {"y": x}


def test_skip_iteration_drops_the_rest_of_the_frame():
    g = (GraphBuilder().add("s", Source, count=4).add("k", SkipOdd).add("a", AddOne)
         .connect("s.value", "k.x").connect("k.y", "a.x"))
    result = SequentialScheduler().run(g.build(), collect=["a.y"])
    assert result.iterations == 4 and result.skipped == 2
    assert result.stats.cells["a"].calls == 2


class Typo(Cell):
    """Return an undeclared output key."""

    outputs = (Output("value", int),)

    def process(self):
        return {"valeu": 1}


class NoDict(Cell):
    """Return a bare value instead of a dict."""

    outputs = (Output("value", int),)

    def process(self):
        return 1


def test_undeclared_output_key_is_a_clear_failure():
    g = GraphBuilder().add("t", Typo, discard=["value"]).build()
    with pytest.raises(CellFailure, match=r"unknown output\(s\) \['valeu'\]; declared "
                                          r"outputs are \['value'\]"):
        SequentialScheduler().run(g, frames=1)


def test_non_dict_return_is_a_clear_failure():
    g = GraphBuilder().add("t", NoDict, discard=["value"]).build()
    with pytest.raises(CellFailure, match=r"process returned int, not a dict of outputs"):
        SequentialScheduler().run(g, frames=1)


def test_construction_failure_names_the_cell():
    class Fragile(Cell):
        """Fails in its constructor."""

        def __init__(self, params=None, **kw):
            super().__init__(params, **kw)
            raise RuntimeError("no licence")

    g = GraphBuilder().add("f", Fragile).build()
    with pytest.raises(CellFailure, match=r"cell 'f' \(Fragile\) failed in construction"):
        SequentialScheduler().run(g, frames=1)


def test_values_pass_by_reference():
    payload = {"big": list(range(10))}
    g = (GraphBuilder().add("c", Constant, value=0).build())
    seen: list[Any] = []

    class Keep(Cell):
        """Keep what arrives."""
        inputs = (Input("v", Any),)
        outputs = (Output("v", Any),)

        def process(self, v):
            seen.append(v)
            return {"v": v}

    class Emit(Cell):
        """Emit the payload."""
        outputs = (Output("v", Any),)

        def process(self):
            return {"v": payload}

    g = (GraphBuilder().add("e", Emit).add("k1", Keep).add("k2", Keep, discard=["v"])
         .connect("e.v", "k1.v").connect("k1.v", "k2.v").build())
    SequentialScheduler().run(g, frames=1)
    assert seen[0] is payload and seen[1] is payload


def test_timing_counts_every_call_and_shares_sum_below_one():
    g = (GraphBuilder().add("s", Source, count=50).add("a", AddOne).add("b", AddOne,
                                                                         discard=["y"])
         .connect("s.value", "a.x").connect("a.y", "b.x"))
    result = SequentialScheduler().run(g.build())
    stats = result.stats.as_dict()
    assert stats["frames"] == 50
    rows = {r["cell"]: r for r in stats["cells"]}
    assert rows["a"]["calls"] == 50 and rows["s"]["calls"] == 51  # the last call ends it
    assert 0 < sum(r["share"] for r in rows.values()) <= 1.0
    assert rows["a"]["median_ms"] <= rows["a"]["p95_ms"]


def test_stop_flag_stops_after_the_current_cell(monkeypatch):
    from graphkit.schedulers import sequential

    class Interrupter(Cell):
        """Request a stop at frame 2, as Ctrl-C would."""
        inputs = (Input("x", int),)
        outputs = (Output("y", int),)
        flag = None

        def process(self, x):
            if x == 2:
                Interrupter.flag.requested = True
            return {"y": x}

    real = sequential.StopFlag

    def capture():
        flag = real()
        Interrupter.flag = flag
        return flag

    monkeypatch.setattr(sequential, "StopFlag", capture)
    g = (GraphBuilder().add("s", Source, count=10).add("i", Interrupter).add("a", AddOne)
         .connect("s.value", "i.x").connect("i.y", "a.x"))
    result = SequentialScheduler().run(g.build(), collect=["a.y"])
    assert result.stopped_by == "interrupt"
    assert result.collected["a.y"] == [1, 2]


# -- property: random DAGs of arithmetic cells equal direct evaluation --------------------

class Lit(Cell):
    """Emit a constant integer."""

    outputs = (Output("y", int),)

    class Params(Params):
        v: int = 0

    def process(self):
        return {"y": self.params.v}


class Mul2(Cell):
    """a * b."""

    inputs = (Input("a", int), Input("b", int))
    outputs = (Output("y", int),)

    def process(self, a, b):
        return {"y": a * b}


@st.composite
def random_dag(draw):
    n_lit = draw(st.integers(1, 4))
    n_ops = draw(st.integers(0, 25))
    nodes = [("lit", draw(st.integers(-5, 5))) for _ in range(n_lit)]
    for i in range(n_ops):
        kind = draw(st.sampled_from(["add1", "sum", "mul"]))
        avail = n_lit + i
        if kind == "add1":
            nodes.append((kind, draw(st.integers(0, avail - 1))))
        else:
            nodes.append((kind, (draw(st.integers(0, avail - 1)),
                                 draw(st.integers(0, avail - 1)))))
    return nodes


def _direct(nodes):
    vals = []
    for kind, arg in nodes:
        if kind == "lit":
            vals.append(arg)
        elif kind == "add1":
            vals.append(vals[arg] + 1)
        elif kind == "sum":
            vals.append(vals[arg[0]] + vals[arg[1]])
        else:
            vals.append(vals[arg[0]] * vals[arg[1]])
    return vals


@settings(max_examples=60, deadline=None)
@given(random_dag())
def test_random_dag_outputs_equal_direct_evaluation(nodes):
    b = GraphBuilder("random")
    for i, (kind, arg) in enumerate(nodes):
        nid = f"n{i}"
        if kind == "lit":
            b.add(nid, Lit, discard=["y"], v=arg)
        elif kind == "add1":
            b.add(nid, AddOne, discard=["y"]).connect(f"n{arg}.y", f"{nid}.x")
        else:
            b.add(nid, Sum2 if kind == "sum" else Mul2, discard=["y"])
            b.connect(f"n{arg[0]}.y", f"{nid}.a").connect(f"n{arg[1]}.y", f"{nid}.b")
    names = [f"n{i}.y" for i in range(len(nodes))]
    result = SequentialScheduler().run(b.build(), frames=2, collect=names)
    expected = _direct(nodes)
    for name, value in zip(names, expected):
        assert result.collected[name] == [value, value]


class _WaitingSource(Cell):
    """Emits a value when the test hands one over; otherwise waits, as a live source
    does, and stops waiting when the run is asked to stop."""

    outputs = (Output("value", int, "a value"),)

    def __init__(self, params=None, **kwargs):
        super().__init__(params, **kwargs)
        self.handed: list[int] = []

    def process(self):
        import time as _time

        from graphkit import Interrupted
        while not self.handed:
            if self.context.stop_requested:
                raise Interrupted
            _time.sleep(0.01)
        self.context.frame_origin_ns = _time.time_ns() - 5_000_000  # made 5 ms ago
        self.context.live_stats.count(self.context.live_stats.received + 1, 0)
        return {"value": self.handed.pop(0)}


def test_a_waiting_source_stops_when_asked_and_live_stats_are_kept():
    import threading

    from graphkit import RunContext
    from graphkit.builtins import Passthrough
    graph = (GraphBuilder("live").add("src", _WaitingSource).add("out", Passthrough)
             .connect("src.value", "out.value").build())
    from graphkit.schedulers.plan import compile_plan
    cells = {s.node_id: s.cell for s in compile_plan(graph).steps}
    context = RunContext(".", "live")
    box = {}
    run = threading.Thread(target=lambda: box.update(result=SequentialScheduler().run(
        graph, context=context, cells=cells, collect=["out.value"])))
    run.start()
    cells["src"].handed += [7, 8]
    import time
    deadline = time.monotonic() + 10
    while cells["src"].handed and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.1)
    context.request_stop()
    run.join(10)
    result = box["result"]
    assert result.stopped_by == "interrupt" and result.collected["out.value"] == [7, 8]
    live = result.stats.live.as_dict()
    assert live["received"] == 2 and live["dropped"] == 0
    assert 5.0 <= live["latency_median_ms"] < 1000
    assert "live" in result.stats.as_dict()
