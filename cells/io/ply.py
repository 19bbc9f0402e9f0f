"""PLY files (meshes and point clouds) read safely: the header is checked before anything
is allocated — every element's declared count must fit in the bytes the file has, so a
3-vertex file that declares 2^31 faces is refused at once — then ``plyfile`` reads the
data and every face must name vertices the file has. (Open3D's reader trusts the counts
and the indices, and crashes on some malformed files.)

The format: Turk, "The PLY Polygon File Format" (1994), as written by
``paulbourke.net/dataformats/ply``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cells.errors import DataError

MAX_HEADER = 1 << 20  # bytes; headers are a few hundred
SCALAR_BYTES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2,
                "int16": 2, "uint16": 2, "int": 4, "uint": 4, "int32": 4, "uint32": 4,
                "float": 4, "float32": 4, "double": 8, "float64": 8}
FORMATS = ("ascii", "binary_little_endian", "binary_big_endian")


@dataclass
class PlyElement:
    """One declared element: its name, count and the least bytes one instance takes
    (a list property takes at least its count's bytes; in ASCII, every value at least a
    digit and a separator)."""

    name: str
    count: int
    min_bytes: int = 0


def read_ply_header(path: str | Path) -> tuple[str, list[PlyElement], int]:
    """The format, the elements and the header's length in bytes of the PLY file ``path``;
    a ``DataError`` naming the file and line for a malformed header or an element count
    that the file's size cannot hold."""
    path = Path(path)
    size = path.stat().st_size
    with path.open("rb") as f:
        head = f.read(MAX_HEADER)
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        raise DataError(f"{path}: not a PLY file (no 'ply' ... 'end_header' header in its "
                        f"first {MAX_HEADER} bytes)")
    header_bytes = head.index(b"\n", end) + 1 if b"\n" in head[end:] else end + 10
    fmt = ""
    elements: list[PlyElement] = []
    for number, raw in enumerate(head[:end].decode("ascii", "replace").splitlines(), 1):
        words = raw.split()
        if not words or words[0] in ("ply", "comment", "obj_info"):
            continue
        where = f"{path}:{number}"
        if words[0] == "format":
            if len(words) < 2 or words[1] not in FORMATS:
                raise DataError(f"{where}: format must be one of {', '.join(FORMATS)}; "
                                f"got {' '.join(words[1:2])!r}")
            fmt = words[1]
        elif words[0] == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise DataError(f"{where}: 'element NAME COUNT' expected; got {raw!r}")
            elements.append(PlyElement(words[1], int(words[2])))
        elif words[0] == "property":
            if not elements:
                raise DataError(f"{where}: a property before any element")
            elements[-1].min_bytes += _property_bytes(words, fmt, where)
    if not fmt:
        raise DataError(f"{path}: the header has no format line")
    body = size - header_bytes
    need = 0
    for e in elements:
        need += e.count * max(e.min_bytes, 1)
        if need > body:
            raise DataError(f"{path}: its header declares {e.count} '{e.name}' elements "
                            f"of at least {max(e.min_bytes, 1)} bytes each, more than the "
                            f"file's {body} bytes of data can hold")
    return fmt, elements, header_bytes


def _property_bytes(words: list[str], fmt: str, where: str) -> int:
    ascii_ = fmt == "ascii"
    if len(words) >= 5 and words[1] == "list":
        if words[2] not in SCALAR_BYTES or words[3] not in SCALAR_BYTES:
            raise DataError(f"{where}: unknown list types {words[2]!r} {words[3]!r}")
        return 2 if ascii_ else SCALAR_BYTES[words[2]]
    if len(words) != 3 or words[1] not in SCALAR_BYTES:
        raise DataError(f"{where}: 'property TYPE NAME' with a known type expected; got "
                        f"{' '.join(words)!r}")
    return 2 if ascii_ else SCALAR_BYTES[words[1]]


@dataclass
class PlyData:
    """What a PLY file holds: vertices (N, 3) float64, their colours (N, 3) uint8 and
    normals (N, 3) float64 (or None), and triangles (M, 3) int64 (polygons fanned), empty
    for a point cloud."""

    vertices: np.ndarray
    colors: np.ndarray | None
    triangles: np.ndarray
    normals: np.ndarray | None = None


def read_ply(path: str | Path) -> PlyData:
    """The vertices, colours and triangles of the PLY file ``path``; a ``DataError``
    naming the file for a malformed header, counts the file cannot hold, unreadable
    data, a vertex element without x, y, z, or a face naming a missing vertex."""
    import plyfile
    path = Path(path)
    read_ply_header(path)
    try:
        ply = plyfile.PlyData.read(str(path))
    except Exception as err:  # plyfile and numpy raise many kinds on corrupt data
        raise DataError(f"{path}: unreadable PLY data ({type(err).__name__}: "
                        f"{str(err)[:200]})") from err
    names = [e.name for e in ply.elements]
    if "vertex" not in names:
        raise DataError(f"{path}: no 'vertex' element (elements: {', '.join(names)})")
    vertex = ply["vertex"].data
    fields = vertex.dtype.names or ()
    if not {"x", "y", "z"} <= set(fields):
        raise DataError(f"{path}: the vertex element has no x, y, z (properties: "
                        f"{', '.join(fields)})")
    def columns(keys: tuple[str, ...], dtype: type) -> np.ndarray | None:
        if not set(keys) <= set(fields):
            return None
        return np.stack([vertex[k] for k in keys], axis=1).astype(dtype)

    vertices = columns(("x", "y", "z"), np.float64)
    triangles = np.zeros((0, 3), np.int64)
    if "face" in names:
        triangles = _triangles(ply["face"].data, len(vertices), path)
    return PlyData(vertices, columns(("red", "green", "blue"), np.uint8), triangles,
                   columns(("nx", "ny", "nz"), np.float64))


def _triangles(faces: np.ndarray, n_vertices: int, path: Path) -> np.ndarray:
    key = next((k for k in ("vertex_indices", "vertex_index") if k in
                (faces.dtype.names or ())), None)
    if key is None:
        raise DataError(f"{path}: the face element has no vertex_indices")
    out = []
    for polygon in faces[key]:
        polygon = np.asarray(polygon, np.int64)
        if len(polygon) >= 3:  # a fan: (0, i, i + 1)
            out.append(np.column_stack([np.full(len(polygon) - 2, polygon[0]),
                                        polygon[1:-1], polygon[2:]]))
    triangles = np.concatenate(out) if out else np.zeros((0, 3), np.int64)
    if len(triangles) and (triangles.min() < 0 or triangles.max() >= n_vertices):
        raise DataError(f"{path}: a face names a vertex outside 0..{n_vertices - 1}")
    return triangles
