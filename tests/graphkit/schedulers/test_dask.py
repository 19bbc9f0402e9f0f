"""The dask scheduler on a LocalCluster of processes: same outputs as the sequential one,
failing frames reported and skipped."""

import pytest

from graphkit import GraphBuilder, GraphkitError
from graphkit.builtins import Counter
from graphkit.schedulers import SequentialScheduler
from graphkit.schedulers.dask_scheduler import DaskScheduler
from graphkit.testing import AddOne, FailAt, Source, Sum2

pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as c:
        yield c.scheduler_address


def _diamond(count):
    return (GraphBuilder("diamond").add("src", Source, count=count)
            .add("left", AddOne).add("right", AddOne).add("join", Sum2)
            .connect("src.value", "left.x", "right.x")
            .connect("left.y", "join.a").connect("right.y", "join.b").build())


def test_same_outputs_as_sequential_in_frame_order(cluster):
    graph = _diamond(23)
    seq = SequentialScheduler().run(graph, collect=["join.y"])
    dist = DaskScheduler(address=cluster, chunk=3).run(graph, collect=["join.y"])
    assert dist.collected["join.y"] == seq.collected["join.y"] == [2 * i + 2 for i in
                                                                    range(23)]
    assert dist.iterations == 23 and dist.stopped_by == "end-of-stream"
    assert dist.stats.cells["join"].calls == 23  # timings merged from the workers


def test_frames_limit(cluster):
    dist = DaskScheduler(address=cluster).run(_diamond(50), frames=7, collect=["join.y"])
    assert len(dist.collected["join.y"]) == 7 and dist.stopped_by == "frames"


def test_failing_frame_is_reported_and_skipped(cluster):
    graph = (GraphBuilder().add("src", Source, count=6).add("bad", FailAt, at=4)
             .connect("src.value", "bad.x").build())
    result = DaskScheduler(address=cluster, on_error="skip").run(graph, collect=["bad.y"])
    assert [v for v in result.collected["bad.y"] if isinstance(v, int)] == [0, 1, 2, 3, 5]
    assert len(result.failures) == 1
    text = str(result.failures[0])
    assert "frame 4 failed in cell 'bad'" in text and "ValueError: boom at 4" in text
    with pytest.raises(GraphkitError, match=r"frame 4 failed in cell 'bad'"):
        DaskScheduler(address=cluster).run(graph)


def test_streaming_sources_are_read_on_the_client(cluster):
    graph = (GraphBuilder("stream").add("c", Counter, stop=11).add("a", AddOne)
             .connect("c.count", "a.x").build())
    seq = SequentialScheduler().run(graph, collect=["a.y"])
    dist = DaskScheduler(address=cluster, chunk=2).run(graph, collect=["a.y"])
    assert dist.collected["a.y"] == seq.collected["a.y"] == list(range(1, 12))
    assert dist.stopped_by == "end-of-stream"
    assert dist.stats.cells["c"].calls == 12 and dist.stats.cells["a"].calls == 11
    limited = DaskScheduler(address=cluster, chunk=3).run(graph, frames=5, collect=["a.y"])
    assert limited.collected["a.y"] == [1, 2, 3, 4, 5] and limited.stopped_by == "frames"


def _with_client_sinks(count):
    from cells.sinks.jsonl_writer import JsonLinesWriter
    from graphkit.builtins import Print
    b = (GraphBuilder("sinks").add("src", Source, count=count).add("a", AddOne)
         .add("show", Print, format="{frame}:{value}").add("log", JsonLinesWriter)
         .connect("src.value", "a.x").connect("a.y", "show.value", "log.value"))
    return b.build()


def test_client_sinks_run_in_frame_order_on_the_client(cluster, tmp_path, capfd):
    import json

    from graphkit.cell import RunContext
    graph = _with_client_sinks(13)
    SequentialScheduler().run(graph, context=RunContext(tmp_path / "seq"))
    seq_out = capfd.readouterr().out
    result = DaskScheduler(address=cluster, chunk=2).run(
        graph, context=RunContext(tmp_path / "dist"))
    dist_out = capfd.readouterr().out  # printed by this process, not by the workers
    assert dist_out == seq_out == "".join(f"{i}:{i + 1}\n" for i in range(13))
    seq_log = (tmp_path / "seq" / "log.jsonl").read_text()
    assert (tmp_path / "dist" / "log.jsonl").read_text() == seq_log
    assert [json.loads(x) for x in seq_log.splitlines()][2] == {"frame": 2, "value": 3}
    assert result.stats.cells["show"].calls == 13  # timed on the client


def test_client_sink_failure_names_cell_and_frame(cluster, tmp_path):
    import numpy as np

    from cells.sinks.jsonl_writer import JsonLinesWriter
    from graphkit import CellFailure
    from graphkit.cell import RunContext
    from graphkit.functional import cell

    @cell
    def explode_at_3(x: int) -> object:
        """Emit an array too big for JSON on frame 3."""
        return np.zeros(20_000) if x == 3 else x

    graph = (GraphBuilder("bad").add("src", Source, count=5).add("e", explode_at_3)
             .add("log", JsonLinesWriter).connect("src.value", "e.x")
             .connect("e.out", "log.value").build())
    with pytest.raises(CellFailure) as info:
        DaskScheduler(address=cluster).run(graph, context=RunContext(tmp_path / "a"))
    assert info.value.cell_id == "log" and info.value.frame == 3
    assert "too big for JSON" in str(info.value)
    lines = (tmp_path / "a" / "log.jsonl").read_text().splitlines()
    assert len(lines) == 3  # what the sink wrote before the failure is kept
    skipped = DaskScheduler(address=cluster, on_error="skip").run(
        graph, context=RunContext(tmp_path / "b"))
    assert len(skipped.failures) == 1 and skipped.iterations == 5
    assert len((tmp_path / "b" / "log.jsonl").read_text().splitlines()) == 4


def test_compare_runs_its_variants_on_the_cluster(cluster, tmp_path):
    from graphkit.compare import make_variants, run_compare
    path = tmp_path / "scored.yaml"
    path.write_text("""
cells:
  src: {cell: "graphkit.testing:Source", params: {count: 9}}
  score: {cell: "graphkit.testing:Scaled"}
connections: [src.value -> score.x]
""")
    variants = make_variants(["score.scale=1,3"])
    local = run_compare(path, variants, frames=None, out_dir=tmp_path / "a",
                        allow_import=True)
    dist = run_compare(path, variants, frames=None, out_dir=tmp_path / "b",
                       allow_import=True,
                       scheduler=DaskScheduler(address=cluster, on_error="skip"))
    assert [r.metrics for r in dist] == [r.metrics for r in local]
    assert [r.metrics["value"] for r in dist] == [4.0, 12.0]
    assert all(r.frames == 9 and r.cell_ms["score"] > 0 for r in dist)


def test_cells_with_state_across_frames_are_refused():
    from graphkit import UsageError
    from graphkit.graph import GraphBuilder as Builder
    from graphkit.testing import AddOne as Base

    class Tracker(Base):
        sequential = True

    graph = Builder("stateful").add("src", Source, count=3).add("t", Tracker).connect(
        "src.value", "t.x").build()
    with pytest.raises(UsageError, match="'t' .*state across frames.*sequential or "
                       "threaded"):
        DaskScheduler(workers=1).run(graph)
