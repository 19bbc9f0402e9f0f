"""Shared fixtures: paths of the bad-graph resources and of the real data folder."""

from pathlib import Path

import pytest

RESOURCES = Path(__file__).parent / "resources"
GRAPHS = RESOURCES / "graphs"
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def graphs_dir() -> Path:
    return GRAPHS
