"""Shared fixtures (paths of the bad-graph resources, in-process Zenoh peers), and the grouping of the tests that
run numba kernels onto one xdist worker."""

import socket
from pathlib import Path

import pytest

from cells.ros.node import NodeSettings

RESOURCES = Path(__file__).parent / "resources"
GRAPHS = RESOURCES / "graphs"
REPO = Path(__file__).resolve().parents[1]
# tests that run the bin-picking kernels (cells/recognition: PPF voting, grids, ICP): on a
# fresh clone each worker would compile them (some 25 s); grouped, one worker does once.
# The conformance tests run every shipped graph (bin_picking_ppf among them) once.
NUMBA_TESTS = ("tests/cells/recognition/", "tests/cells/binpicking/", "binpicking.md",
               "bin_picking", "test_taps.py",
               "test_conformance.py")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if any(key in item.nodeid for key in NUMBA_TESTS):
            item.add_marker(pytest.mark.xdist_group("numba"))


@pytest.fixture
def graphs_dir() -> Path:
    return GRAPHS


# -- in-process Zenoh peers: a camera node listening on a free localhost port, and the
# ``ros2`` params that connect the cells under test to it (no router, no multicast) -----


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def camera_settings(endpoint) -> NodeSettings:
    """The publishing side (a Kinect driver): listens, connects nowhere."""
    return NodeSettings("kinect", "/", 0, (), (endpoint,))


@pytest.fixture
def ros2_params(endpoint) -> dict:
    """The graph side: connects to the camera, listens nowhere."""
    return {"connect": [endpoint], "listen": []}
