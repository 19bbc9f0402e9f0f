"""graphkit compare: variants from --vary, identical frames, metrics averaged, reports."""

import json

import pytest

from graphkit.cli import main
from graphkit.compare import make_variants, run_compare, split_values
from graphkit.errors import UsageError

GRAPH = """
graph: scored
cells:
  src: {cell: "graphkit.testing:Source", params: {count: 6}}
  step: {cell: "graphkit.testing:AddOne"}
  fail: {cell: "graphkit.testing:FailAt", params: {at: 99}}
  score: {cell: "graphkit.testing:Scaled", params: {scale: 1.0}}
connections:
  - src.value -> step.x
  - step.y -> fail.x
  - fail.y -> score.x
"""


@pytest.fixture
def graph_file(tmp_path):
    path = tmp_path / "scored.yaml"
    path.write_text(GRAPH)
    return path


def test_variants_are_the_product_of_the_vary_options():
    variants = make_variants(["a/seg.k=1,2", "b.cell=X,Y"])
    assert [v.name for v in variants] == ["seg.k=1, b.cell=X", "seg.k=1, b.cell=Y",
                                          "seg.k=2, b.cell=X", "seg.k=2, b.cell=Y"]
    assert variants[1].sets == ["a/seg.k=1", "b.cell=Y"]
    assert split_values("[1,2],'a,b',3") == ["[1,2]", "'a,b'", "3"]


@pytest.mark.parametrize("bad, message", [
    ([], "at least one --vary"), (["nodot=1,2"], "cell.param=value"),
    (["a.k=1,,2"], "no empty values"), (["a.k=1,1"], "a value twice"),
    (["a.k=1,2", "a.k=3"], "the same cell.param")])
def test_bad_vary_options_are_usage_errors(bad, message):
    with pytest.raises(UsageError, match=message):
        make_variants(bad)


def test_metrics_are_averaged_per_variant_on_identical_frames(graph_file, tmp_path):
    results = run_compare(graph_file, make_variants(["score.scale=1,10"]), frames=None,
                          out_dir=tmp_path / "out", allow_import=True)
    # frames 0..5 -> x = 1..6, mean 3.5; the same frames reach both variants
    assert [r.metrics["value"] for r in results] == [3.5, 35.0]
    assert all(r.frames == 6 and r.scored_frames == 6 for r in results)
    assert set(results[0].cell_ms) == {"src", "step", "fail", "score"}


def test_failing_frames_are_skipped_and_reported_per_variant(graph_file, tmp_path):
    results = run_compare(graph_file, make_variants(["fail.at=3,99"]), frames=None,
                          out_dir=tmp_path / "out", allow_import=True)
    assert len(results[0].failures) == 1 and "boom at 3" in results[0].failures[0]
    assert results[0].metrics["value"] == pytest.approx((1 + 2 + 4 + 5 + 6) / 5)
    assert results[1].failures == [] and results[1].metrics["value"] == 3.5


def test_cli_prints_table_and_writes_reports(graph_file, tmp_path, capsys):
    out = tmp_path / "cmp"
    code = main(["compare", str(graph_file), "--allow-import", "--vary",
                 "score.scale=1,2", "--frames", "4", "--out", str(out), "-q"])
    assert code == 0
    printed = capsys.readouterr().out
    assert "score.scale=1" in printed and "score.scale=2" in printed and "ms/frame" in printed
    data = json.loads((out / "compare.json").read_text())
    assert data["metric"] == "value"  # the first metric that is not a count
    assert [v["metrics"]["value"] for v in data["variants"]] == [2.5, 5.0]
    assert "| score.scale=2 |" in (out / "compare.md").read_text()
    assert (out / "compare.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_reports_problems_of_every_variant_before_running(graph_file, tmp_path,
                                                              capsys):
    code = main(["compare", str(graph_file), "--allow-import", "--vary",
                 "score.scale=1,oops", "--out", str(tmp_path / "x")])
    assert code == 2
    err = capsys.readouterr().err
    assert "[variant score.scale=oops]" in err and "scale" in err
    assert not (tmp_path / "x").exists()  # nothing was run


def test_cli_unknown_metric(graph_file, tmp_path, capsys):
    code = main(["compare", str(graph_file), "--allow-import", "--vary", "score.scale=1,2",
                 "--metric", "nope", "--out", str(tmp_path / "y"), "-q"])
    assert code == 2 and "--metric 'nope'" in capsys.readouterr().err
