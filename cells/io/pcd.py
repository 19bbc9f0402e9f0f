"""PCD files (PCL's point cloud format) through ``pypcd4``, with checks of our own first.

Reading keeps what PCL writes: organization (``HEIGHT > 1`` → ``(H, W, 3)``), NaN points,
packed ``rgb``/``rgba`` colors, ``normal_x/y/z`` and a ``label`` field. Old ``VERSION .5``
headers (as in PCL's test data) are upgraded before parsing. Every declared size is checked
against the bytes actually in the file before anything is allocated, so a truncated or
hostile file gives a :class:`PcdError` naming the file, never a crash or a huge allocation.
Writing is atomic and binary_compressed by default.
"""

from __future__ import annotations

import io
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cells.errors import DataError
from cells.types import PointCloud
from graphkit.atomic import atomic_open

MAX_POINTS = 50_000_000
_HEADER_BYTES = 65536  # 64 header lines of up to 1 KiB
# LZF, PCL's compression, emits at least 3 bytes per back-reference of at most 264 bytes:
# a compressed block cannot hold more than about 88 times its size
MAX_LZF_RATIO = 90
_HEADER_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT",
                "VIEWPOINT", "POINTS", "DATA")
_TYPES = {("F", 4): np.float32, ("F", 8): np.float64, ("U", 1): np.uint8,
          ("U", 2): np.uint16, ("U", 4): np.uint32, ("U", 8): np.uint64, ("I", 1): np.int8,
          ("I", 2): np.int16, ("I", 4): np.int32, ("I", 8): np.int64}


class PcdError(DataError):
    """A PCD file that cannot be read; the message names the file and what is wrong."""


@dataclass
class PcdHeader:
    fields: list[str]
    sizes: list[int]
    types: list[str]
    counts: list[int]
    width: int
    height: int
    viewpoint: list[float]
    points: int
    data: str

    @property
    def itemsize(self) -> int:
        return sum(s * c for s, c in zip(self.sizes, self.counts))


def _parse_header(raw: bytes, name: str) -> tuple[PcdHeader, int]:
    """Parse the text header; return it and the offset where the data starts."""
    values: dict[str, list[str]] = {}
    offset = 0
    for _ in range(64):
        end = raw.find(b"\n", offset)
        if end < 0:
            raise PcdError(f"{name}: header ends before its DATA line")
        line = raw[offset:end].decode("ascii", errors="replace").strip()
        offset = end + 1
        if not line or line.startswith("#"):
            continue
        key, *rest = line.split()
        if key not in _HEADER_KEYS:
            raise PcdError(f"{name}: unknown header line '{line[:60]}'")
        values[key] = rest
        if key == "DATA":
            break
    else:
        raise PcdError(f"{name}: no DATA line in the first 64 header lines")
    for key in ("FIELDS", "SIZE", "TYPE", "WIDTH", "HEIGHT", "DATA"):
        if key not in values:
            raise PcdError(f"{name}: header has no {key} line")
    try:
        fields = values["FIELDS"]
        n = len(fields)
        sizes = [int(s) for s in values["SIZE"]]
        counts = [int(c) for c in values.get("COUNT", ["1"] * n)]
        width, height = int(values["WIDTH"][0]), int(values["HEIGHT"][0])
        points = int(values["POINTS"][0]) if "POINTS" in values else width * height
        viewpoint = [float(v) for v in values.get("VIEWPOINT", ["0", "0", "0", "1", "0", "0", "0"])]
    except (ValueError, IndexError) as err:
        raise PcdError(f"{name}: malformed header number ({err})") from err
    types = values["TYPE"]
    if not (len(sizes) == len(types) == len(counts) == n):
        raise PcdError(f"{name}: FIELDS, SIZE, TYPE and COUNT have different lengths "
                       f"({n}, {len(sizes)}, {len(types)}, {len(counts)})")
    for f, t, s, c in zip(fields, types, sizes, counts):
        if (t, s) not in _TYPES:
            raise PcdError(f"{name}: field '{f}' has unsupported TYPE {t} SIZE {s}")
        if c < 1:
            raise PcdError(f"{name}: field '{f}' has COUNT {c}")
    if width < 0 or height < 0 or points < 0 or width * height != points:
        raise PcdError(f"{name}: WIDTH {width} × HEIGHT {height} does not equal POINTS "
                       f"{points}")
    if points > MAX_POINTS:
        raise PcdError(f"{name}: declares {points} points, more than the {MAX_POINTS} "
                       "this reader accepts")
    data = values["DATA"][0].lower() if values["DATA"] else ""
    if data not in ("ascii", "binary", "binary_compressed"):
        raise PcdError(f"{name}: DATA '{data}' is not ascii, binary or binary_compressed")
    return PcdHeader(fields, sizes, types, counts, width, height, viewpoint, points,
                     data), offset


def _check_data(header: PcdHeader, body: bytes, name: str, body_size: int | None = None,
                ) -> None:
    """Every size the header declares must fit in the bytes of the data, so nothing is
    allocated beyond a bound set by the file's size. ``body`` is the data (or, with
    ``body_size``, its first bytes at least: the compressed-size words)."""
    size = len(body) if body_size is None else body_size
    need = header.points * header.itemsize
    if header.data == "ascii":
        values = header.points * sum(header.counts)
        if 2 * values > size + 1:  # each value: a digit and a separator at least
            raise PcdError(f"{name}: truncated: {header.points} points of "
                           f"{sum(header.counts)} values each need at least {2 * values} "
                           f"bytes of ascii data, the file has {size}")
    if header.data == "binary" and size < need:
        raise PcdError(f"{name}: truncated: {header.points} points need {need} bytes of "
                       f"binary data, the file has {size}")
    if header.data == "binary_compressed" and header.points:
        if size < 8 or len(body) < 8:
            raise PcdError(f"{name}: truncated: no compressed-size words")
        compressed, uncompressed = struct.unpack("II", body[:8])
        if uncompressed != need:
            raise PcdError(f"{name}: compressed block says {uncompressed} bytes but "
                           f"{header.points} points of these fields need {need}")
        if compressed > size - 8:
            raise PcdError(f"{name}: truncated: compressed block of {compressed} bytes, "
                           f"the file has {size - 8}")
        if need > MAX_LZF_RATIO * compressed + 1024:
            raise PcdError(f"{name}: {header.points} points of these fields need {need} "
                           f"bytes, more than a compressed block of {compressed} bytes "
                           f"can hold")


def _normalized_header(h: PcdHeader) -> bytes:
    lines = ["VERSION 0.7", "FIELDS " + " ".join(h.fields),
             "SIZE " + " ".join(map(str, h.sizes)), "TYPE " + " ".join(h.types),
             "COUNT " + " ".join(map(str, h.counts)), f"WIDTH {h.width}",
             f"HEIGHT {h.height}", "VIEWPOINT " + " ".join(map(str, h.viewpoint)),
             f"POINTS {h.points}", f"DATA {h.data}"]
    return ("\n".join(lines) + "\n").encode()


def check_pcd(path: str | Path) -> PcdHeader:
    """The header of a PCD file, with every size it declares checked against the file's
    size, reading only the header (at most 64 KiB) and the compressed-size words: what
    ``read_pcd`` checks before it reads, so a source can refuse a bad file before a run."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            raw = f.read(_HEADER_BYTES)
            size = path.stat().st_size
    except OSError as err:
        raise PcdError(f"{path}: cannot read ({err.strerror or err})") from err
    header, offset = _parse_header(raw, str(path))
    _check_data(header, raw[offset:offset + 8], str(path), size - offset)
    return header


def read_pcd_fields(path: str | Path) -> tuple[PcdHeader, np.ndarray]:
    """The header and the raw structured array (one record per point) of a PCD file."""
    from pypcd4 import PointCloud as PypcdCloud

    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise PcdError(f"{path}: cannot read ({err.strerror or err})") from err
    header, offset = _parse_header(raw, str(path))
    body = raw[offset:]
    _check_data(header, body, str(path))
    if header.points == 0:
        dtype = np.dtype([(f, _TYPES[(t, s)]) for f, t, s in
                          zip(header.fields, header.types, header.sizes)])
        return header, np.empty(0, dtype)
    try:
        pc = PypcdCloud.from_fileobj(io.BytesIO(_normalized_header(header) + body))
    except Exception as err:  # pypcd4/lzf/numpy raise many kinds on corrupt data
        raise PcdError(f"{path}: corrupt {header.data} data ({type(err).__name__}: "
                       f"{err})") from err
    data = np.atleast_1d(pc.pc_data)  # ASCII files of one point load as a scalar record
    if len(data) != header.points:
        raise PcdError(f"{path}: holds {len(data)} points, the header says {header.points}")
    return header, data


def unpack_rgb(packed: np.ndarray) -> np.ndarray:
    """(N,) packed PCL rgb/rgba (uint32 or float32 bits) → (N, 3) uint8 RGB."""
    v = np.ascontiguousarray(packed).view(np.uint32)
    return np.stack([(v >> 16) & 255, (v >> 8) & 255, v & 255], axis=-1).astype(np.uint8)


def pack_rgba(colors: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 RGB → (N,) uint32 PCL rgba with alpha 255."""
    c = colors.astype(np.uint32)
    return (np.uint32(255) << 24) | (c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]


def read_pcd(path: str | Path) -> PointCloud:
    """Read a PCD file into a :class:`PointCloud` (organized when ``HEIGHT > 1``).

    Uses fields x, y, z (required), rgb or rgba, normal_x/y/z, and label.
    """
    header, data = read_pcd_fields(path)
    names = set(data.dtype.names or ())
    missing = {"x", "y", "z"} - names
    if missing:
        raise PcdError(f"{path}: no {'/'.join(sorted(missing))} field; fields are "
                       f"{', '.join(header.fields)}")
    points = np.stack([data["x"], data["y"], data["z"]], axis=-1).astype(np.float32)
    colors = normals = labels = None
    for key in ("rgba", "rgb"):
        if key in names:
            if data.dtype[key].itemsize != 4 or data.dtype[key].shape:
                raise PcdError(f"{path}: field '{key}' is {data.dtype[key]}; packed colours "
                               "are one 4-byte value per point")
            colors = unpack_rgb(data[key])
            break
    if {"normal_x", "normal_y", "normal_z"} <= names:
        normals = np.stack([data["normal_x"], data["normal_y"], data["normal_z"]],
                           axis=-1).astype(np.float32)
    if "label" in names:
        labels = data["label"].astype(np.uint32)
    if header.height > 1:
        shape = (header.height, header.width)
        points = points.reshape(*shape, 3)
        colors = None if colors is None else colors.reshape(*shape, 3)
        normals = None if normals is None else normals.reshape(*shape, 3)
        labels = None if labels is None else labels.reshape(shape)
    return PointCloud(points, colors, normals, labels)


def write_pcd(path: str | Path, cloud: PointCloud, encoding: str = "binary_compressed",
              viewpoint: Any = None) -> Path:
    """Write ``cloud`` atomically as PCD; organized clouds keep WIDTH × HEIGHT."""
    from pypcd4 import Encoding
    from pypcd4 import PointCloud as PypcdCloud

    flat = cloud.flat()
    arrays: list[np.ndarray] = [flat.points[:, 0], flat.points[:, 1], flat.points[:, 2]]
    fields, types = ["x", "y", "z"], [np.float32] * 3
    if flat.colors is not None:
        arrays.append(pack_rgba(flat.colors))
        fields.append("rgba")
        types.append(np.uint32)
    if flat.normals is not None:
        arrays += [flat.normals[:, 0], flat.normals[:, 1], flat.normals[:, 2]]
        fields += ["normal_x", "normal_y", "normal_z"]
        types += [np.float32] * 3
    if flat.labels is not None:
        arrays.append(flat.labels)
        fields.append("label")
        types.append(np.uint32)
    pc = PypcdCloud.from_points(arrays, tuple(fields), tuple(types))
    height, width = cloud.shape if cloud.organized else (1, len(cloud))
    update: dict[str, Any] = {"width": width, "height": height}
    if viewpoint is not None:
        update["viewpoint"] = tuple(float(v) for v in viewpoint)
    pc = PypcdCloud(pc.metadata.model_copy(update=update), pc.pc_data)
    enc = {"ascii": Encoding.ASCII, "binary": Encoding.BINARY,
           "binary_compressed": Encoding.BINARY_COMPRESSED}[encoding]
    path = Path(path)
    with atomic_open(path, "wb") as handle:
        pc.save(handle, encoding=enc)
    return path


class PointCloudTaps:
    """How ``--tap`` records a :class:`PointCloud` (registered in the ``graphkit.taps``
    entry-point group): as PCD, keeping organization, colours, normals and labels."""

    suffix = ".pcd"

    @staticmethod
    def save(path: str | Path, cloud: PointCloud) -> None:
        write_pcd(path, cloud)

    @staticmethod
    def load(path: str | Path) -> PointCloud:
        return read_pcd(path)

