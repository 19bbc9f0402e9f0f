"""Included sub-graphs: exposed ports, namespaced ids, args, overrides, include cycles."""

import pytest

from graphkit import GraphCheckError, load_graph
from graphkit.schedulers import ABSENT, SequentialScheduler
from tests.conftest import GRAPHS


def _values(graph, name):
    out = SequentialScheduler().run(graph, collect=[name]).collected[name]
    return [v for v in out if v is not ABSENT]


def test_sub_graph_cells_get_namespaced_ids():
    g = load_graph(GRAPHS / "with_sub.yaml")
    assert set(g.nodes) == {"counter", "thin/pick", "thin/junction", "show"}
    assert g.nodes["thin/pick"].params.n == 3  # the including file's args win


def test_sub_graph_runs_through_exposed_ports():
    g = load_graph(GRAPHS / "with_sub.yaml")
    assert _values(g, "thin/junction.value") == [0, 3]


def test_set_reaches_inside_a_sub_graph():
    g = load_graph(GRAPHS / "with_sub.yaml", overrides=["thin/pick.n=2"], args={"limit": 5})
    assert _values(g, "thin/junction.value") == [0, 2, 4]


def test_set_on_a_sub_graph_sets_its_argument():
    g = load_graph(GRAPHS / "with_sub.yaml", overrides=["thin.n=4"])
    assert g.nodes["thin/pick"].params.n == 4


def test_unknown_exposed_port_is_reported(tmp_path):
    f = tmp_path / "g.yaml"
    f.write_text(f"cells:\n  c: {{cell: Counter}}\n  t:\n    graph: {GRAPHS / 'sub_every.yaml'}\n"
                 "  p: {cell: Print}\nconnections:\n  - c.count -> t.vale\n"
                 "  - t.value -> p.value\n")
    with pytest.raises(GraphCheckError, match=r"sub-graph 't' exposes no input 'vale'; did "
                                              r"you mean 'value'\?"):
        load_graph(f)


def test_unconnected_exposed_input_names_the_exposure(tmp_path):
    f = tmp_path / "g.yaml"
    f.write_text(f"cells:\n  t:\n    graph: {GRAPHS / 'sub_every.yaml'}\n    discard: []\n"
                 "  p: {cell: Print}\nconnections:\n  - t.value -> p.value\n")
    with pytest.raises(GraphCheckError, match=r"required input 't/pick.value' \(exposed as "
                                              r"'t.value'\)"):
        load_graph(f)


def test_problem_inside_sub_graph_points_into_its_file(tmp_path):
    sub = tmp_path / "sub.yaml"
    sub.write_text("inputs: {value: p.value}\ncells:\n  p:\n    cell: Print\n"
                   "    params: {formt: x}\n")
    main = tmp_path / "main.yaml"
    main.write_text("cells:\n  c: {cell: Counter}\n  s: {graph: sub.yaml}\n"
                    "connections:\n  - c.count -> s.value\n")
    with pytest.raises(GraphCheckError, match=r"sub.yaml:5:14: cell 's/p' \(Print\) has no "
                                              r"param 'formt'; did you mean 'format'\?"):
        load_graph(main)


def test_include_cycle_is_reported(tmp_path):
    (tmp_path / "a.yaml").write_text("cells:\n  b: {graph: b.yaml}\n")
    (tmp_path / "b.yaml").write_text("cells:\n  a: {graph: a.yaml}\n")
    with pytest.raises(GraphCheckError, match=r"sub-graphs include each other"):
        load_graph(tmp_path / "a.yaml")


def test_missing_sub_graph_file_points_at_the_include(tmp_path):
    (tmp_path / "a.yaml").write_text("cells:\n  x:\n    graph: nope.yaml\n")
    with pytest.raises(GraphCheckError, match=r"a.yaml:2:3: graph file '.*nope.yaml' does "
                                              r"not exist"):
        load_graph(tmp_path / "a.yaml")


def test_unknown_arg_passed_to_sub_graph(tmp_path):
    (tmp_path / "a.yaml").write_text(f"cells:\n  x:\n    graph: {GRAPHS / 'sub_every.yaml'}\n"
                                     "    args: {m: 3}\n")
    with pytest.raises(GraphCheckError, match=r"a.yaml:4:12: graph .* has no argument 'm'"):
        load_graph(tmp_path / "a.yaml")
