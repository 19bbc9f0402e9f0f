"""Checks of sink file names, done when the graph is checked (before anything runs)."""

from __future__ import annotations

from pathlib import PurePosixPath


def check_prefix(prefix: str) -> str:
    """A file-name prefix inside the run folder: not empty, not a folder, no '..' step.
    (Absolute prefixes pass here; the run refuses them unless --allow-absolute-paths.)"""
    if not prefix or prefix.endswith("/"):
        raise ValueError("must name a file prefix, e.g. 'frame_' or 'clouds/f_'")
    if ".." in PurePosixPath(prefix).parts:
        raise ValueError("must stay inside the run folder (no '..')")
    return prefix
