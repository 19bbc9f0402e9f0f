"""Shared fixtures (paths of the bad-graph resources), and the grouping of the tests that
run numba kernels onto one xdist worker."""

from pathlib import Path

import pytest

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
