"""Every graph file in graphs/ passes its checks, and names its Kinect source 'kinect'."""

import pytest

from graphkit import load_graph
from graphkit.build import is_subgraph
from graphkit.errors import GraphCheckError
from tests.conftest import REPO

GRAPHS = sorted((REPO / "graphs").glob("*.yaml"))


@pytest.mark.parametrize("path", GRAPHS, ids=[g.name for g in GRAPHS])
def test_shipped_graph_checks_clean(path):
    if is_subgraph(path):  # checked where it is included; run alone, it says so
        with pytest.raises(GraphCheckError, match="is a sub-graph: it takes inputs"):
            load_graph(path)
        includers = [g for g in GRAPHS if f"graph: {path.name}" in g.read_text()]
        assert includers, f"no shipped graph includes the sub-graph {path.name}"
        return
    graph = load_graph(path)
    assert graph.warnings == (), graph.warnings
    sources = [nid for nid, n in graph.nodes.items() if n.cls.name == "KinectSource"]
    # 'kinect', or 'kinect' inside an included sub-graph ('tabletop/kinect')
    assert [s.rsplit("/", 1)[-1] for s in sources] in ([], ["kinect"])


@pytest.mark.parametrize("path", [p for p in GRAPHS if "KinectSource" in p.read_text()],
                         ids=lambda p: p.name)
def test_kinect_graphs_accept_file_backends(path):
    load_graph(path, overrides=["kinect.backend=pcd",
                                "kinect.path=any.pcd"])
