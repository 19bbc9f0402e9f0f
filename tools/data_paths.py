"""Where the tools find real data: ``../shared/data`` beside the checkout when it is there
(the larger set), else the clone's own ``tests/data`` (the files the tests carry)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"
CARRIED = ROOT / "tests" / "data"


def real_data(folder: str) -> Path:
    """``mosd`` or ``pcl``: the shared folder when present, else the carried one."""
    shared = SHARED / folder
    return shared if shared.is_dir() else CARRIED / folder
