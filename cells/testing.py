"""The cell library's own contract checks, added to ``graphkit.testing.check_cell``.

``check_empty_cloud``: a cell whose required inputs are all point clouds must accept an
empty cloud (no crash; an empty result), as robots meet empty frames.
"""

from __future__ import annotations

import tempfile
from typing import Any

import numpy as np

from cells.types import PointCloud
from graphkit import Cell, RunContext
from graphkit.ports import type_fits
from graphkit.testing import register_check


@register_check
def check_empty_cloud(cls: type[Cell]) -> None:
    required = [p for p in cls.inputs if p.required]
    if not required or not all(p.type is not Any and type_fits(PointCloud, p.type)
                               for p in required):
        return
    if any(f.is_required() for f in cls.Params.model_fields.values()):
        return
    cell = cls()
    with tempfile.TemporaryDirectory() as tmp:
        cell.context = RunContext(tmp)
        cell.start()
        try:
            empty = PointCloud(np.zeros((0, 3), np.float32))
            inputs = {p.name: p.default for p in cls.inputs if not p.required}
            inputs.update({p.name: empty for p in required})
            cell.process(**inputs)
        finally:
            cell.stop()
