"""Small, JSON-able previews of the values that flow along edges, for the HTML report.

A value previews itself when it has ``__graphkit_preview__()`` (the cell library's point
clouds and frames do), returning one of the forms below; numpy arrays and plain data are
handled here. Forms:

- ``{"kind": "points", "x", "y", "z": [...], "color": [...], "n": N}`` — ≤ ``MAX_POINTS``
  points (metres) and CSS colours, N the points in the value;
- ``{"kind": "image", "png": base64, "shape": [H, W], "what": "labels" | "depth" | "rgb"}``;
- ``{"kind": "text", "text": ...}``;
- ``{"kind": "group", "items": [{"title": ..., **preview}, ...]}``.
"""

from __future__ import annotations

import base64
import io
import json
from typing import Any

import numpy as np

MAX_POINTS = 4000
MAX_TEXT = 4000

# a fixed, distinguishable palette: label k gets PALETTE[k % len]; 0 is "nothing"
PALETTE = np.array([
    (40, 40, 40), (150, 150, 150), (230, 25, 75), (60, 180, 75), (255, 225, 25),
    (0, 130, 200), (245, 130, 48), (145, 30, 180), (70, 240, 240), (240, 50, 230),
    (210, 245, 60), (250, 190, 212), (0, 128, 128), (220, 190, 255), (170, 110, 40),
    (255, 250, 200), (128, 0, 0), (170, 255, 195), (128, 128, 0), (255, 215, 180)],
    np.uint8)


def label_colors(labels: np.ndarray) -> np.ndarray:
    """(…, 3) uint8 RGB of integer labels from the fixed palette (0 dark, 1 grey)."""
    return PALETTE[np.asarray(labels, np.int64) % len(PALETTE)]


def png_base64(rgb: np.ndarray) -> str:
    """(H, W, 3) or (H, W) uint8 image as base64 PNG text."""
    from PIL import Image
    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb)).save(buffer, format="PNG", optimize=False)
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def image_preview(image: np.ndarray, what: str | None = None) -> dict[str, Any]:
    """An image preview: integer arrays as coloured labels, floats as a depth/heat map
    (NaN black), (H, W, 3) uint8 as RGB."""
    image = np.asarray(image)
    if image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8:
        rgb, what = image, what or "rgb"
    elif image.dtype == bool:
        rgb, what = (image.astype(np.uint8) * 255), what or "mask"
    elif np.issubdtype(image.dtype, np.integer):
        rgb, what = label_colors(image), what or "labels"
    else:
        values = image.astype(np.float64)
        finite = np.isfinite(values)
        rgb = np.zeros(values.shape + (3,), np.uint8)
        if finite.any():
            lo, hi = np.percentile(values[finite], [1, 99])
            t = np.clip((values - lo) / max(hi - lo, 1e-12), 0, 1)
            from matplotlib import colormaps
            rgb = (colormaps["turbo"](t)[..., :3] * 255).astype(np.uint8)
            rgb[~finite] = 0
        what = what or "depth"
    return {"kind": "image", "png": png_base64(rgb), "shape": list(image.shape[:2]),
            "what": what}


def points_preview(xyz: np.ndarray, rgb: np.ndarray | None = None,
                   labels: np.ndarray | None = None, seed: int = 0) -> dict[str, Any]:
    """A 3D scatter of finite points, subsampled to MAX_POINTS; coloured by labels when
    given, else by RGB, else by depth (z)."""
    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    keep = np.isfinite(xyz).all(axis=1)
    idx = np.flatnonzero(keep)
    n = len(idx)
    if n > MAX_POINTS:
        rng = np.random.default_rng(seed)
        if labels is not None:  # objects (labels >= 2) get up to half of the points
            flat = np.asarray(labels).reshape(-1)[idx]
            objects, rest = idx[flat >= 2], idx[flat < 2]
            k = min(len(objects), MAX_POINTS // 2)
            idx = np.sort(np.concatenate([rng.choice(objects, k, replace=False),
                                          rng.choice(rest, min(len(rest), MAX_POINTS - k),
                                                     replace=False)]))
        else:
            idx = np.sort(rng.choice(idx, MAX_POINTS, replace=False))
    pts = xyz[idx]
    if labels is not None:
        colors = label_colors(np.asarray(labels).reshape(-1)[idx])
    elif rgb is not None:
        colors = np.asarray(rgb).reshape(-1, 3)[idx].astype(np.uint8)
    else:
        colors = None
    out = {"kind": "points", "x": np.round(pts[:, 0], 4).tolist(),
           "y": np.round(pts[:, 1], 4).tolist(), "z": np.round(pts[:, 2], 4).tolist(),
           "n": int(n)}
    out["color"] = ([f"rgb({r},{g},{b})" for r, g, b in colors.tolist()]
                    if colors is not None else np.round(pts[:, 2], 4).tolist())
    return out


def text_preview(value: Any) -> dict[str, Any]:
    try:
        text = json.dumps(_plain(value), indent=1)
    except (TypeError, ValueError):
        text = repr(value)
    if len(text) > MAX_TEXT:
        text = text[:MAX_TEXT] + f"\n… ({len(text) - MAX_TEXT} more characters)"
    return {"kind": "text", "text": text}


def _plain(value: Any, depth: int = 0) -> Any:
    if depth > 6:
        return "…"
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        if value.size <= 32:
            return value.tolist()
        return f"ndarray shape={value.shape} dtype={value.dtype}"
    if isinstance(value, dict):
        return {str(k): _plain(v, depth + 1) for k, v in list(value.items())[:50]}
    if isinstance(value, list | tuple):
        items = [_plain(v, depth + 1) for v in value[:50]]
        return items + ([f"… {len(value) - 50} more"] if len(value) > 50 else [])
    if hasattr(value, "as_dict"):
        return _plain(value.as_dict(), depth + 1)
    return repr(value)[:200]


def preview(value: Any) -> dict[str, Any]:
    """The preview of any value (never raises: a failing preview becomes text)."""
    try:
        custom = getattr(value, "__graphkit_preview__", None)
        if custom is not None:
            return custom()
        if isinstance(value, np.ndarray):
            if value.ndim == 2 and min(value.shape) > 1 and value.shape[1] != 3:
                return image_preview(value)
            if value.ndim == 3 and value.shape[2] == 3 and value.dtype == np.uint8:
                return image_preview(value)
            if value.ndim == 2 and value.shape[1] == 3 and value.shape[0] > 32:
                return points_preview(value)
        return text_preview(value)
    except Exception as err:  # a preview must not break the report
        return {"kind": "text", "text": f"(no preview: {type(err).__name__}: {err})"}
