"""Turn cell values into plain JSON data: numbers, strings, lists and dicts."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

MAX_ARRAY = 10_000  # elements; a bigger array belongs in a PCD/NPZ file, not a JSON line


def to_jsonable(value: Any, where: str = "value") -> Any:
    """``value`` as JSON data. numpy arrays and scalars become lists and numbers, objects
    with ``as_dict()`` (descriptions, detections) or dataclasses become dicts; NaN and
    infinities become None. Raises TypeError naming ``where`` for anything else."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.ndarray):
        if value.size > MAX_ARRAY:
            raise TypeError(f"{where}: array of {value.size} elements is too big for JSON "
                            f"(limit {MAX_ARRAY}); write it with a PCD or NPZ sink")
        return to_jsonable(value.tolist(), where)
    if isinstance(value, dict):
        return {str(k): to_jsonable(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if hasattr(value, "as_dict"):
        return to_jsonable(value.as_dict(), where)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return to_jsonable({f.name: getattr(value, f.name)
                            for f in dataclasses.fields(value)}, where)
    raise TypeError(f"{where}: cannot write a {type(value).__name__} as JSON")
