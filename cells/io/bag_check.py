"""A walk over a ROS 1 bag's records before ``rosbags`` reads it: every declared length must
fit in the bytes that follow it, and every chunk's declared uncompressed size must be one
its compressed bytes could give, so a hostile length is refused instead of allocated.

The format: ROS wiki, "Bags/Format/2.0": ``#ROSBAG V2.0\\n``, then records of a 4-byte
header length, the header (fields of a 4-byte length and ``name=value``), a 4-byte data
length and the data; chunk records (``op`` 5) give ``compression`` and ``size``.
"""

from __future__ import annotations

import struct
from pathlib import Path

from cells.errors import DataError

MAGIC = b"#ROSBAG V2.0\n"
OP_CHUNK = 5
MAX_HEADER = 1 << 20  # bytes; record headers are a few dozen
# the most uncompressed bytes a chunk may declare per compressed byte: lz4 gives at most
# 255 bytes per input byte; bz2 can give more, but chunks of sensor messages never come
# near this cap
MAX_RATIO = {"none": 1, "lz4": 255, "bz2": 2000}


def check_ros1_bag(path: str | Path) -> None:
    """Raise a ``DataError`` naming the file and the byte offset if a record of the ROS 1
    bag ``path`` declares more bytes than the file holds. Reads the record headers only
    (seeks over the data), so it is cheap on bags of gigabytes."""
    path = Path(path)
    size_of_file = path.stat().st_size
    with path.open("rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            raise DataError(f"{path}: not a ROS 1 bag (no '#ROSBAG V2.0' line)")
        at = len(MAGIC)
        while at < size_of_file:
            header_len = _length(f, at, size_of_file, path, "record header")
            if header_len > MAX_HEADER:
                raise DataError(f"{path}: the record header at byte {at} declares "
                                f"{header_len} bytes, more than {MAX_HEADER}")
            header = _fields(f.read(header_len), path, at)
            at += 4 + header_len
            data_len = _length(f, at, size_of_file, path, "record data")
            if header.get("op") == bytes([OP_CHUNK]) and len(header.get("size", b"")) == 4:
                _check_chunk(header, data_len, path, at)
            at += 4 + data_len
            f.seek(at)


def _check_chunk(header: dict[str, bytes], data_len: int, path: Path, at: int) -> None:
    size = struct.unpack("<I", header["size"])[0]
    kind = header.get("compression", b"none").decode("ascii", "replace")
    if kind not in MAX_RATIO:
        raise DataError(f"{path}: chunk at byte {at} has unknown compression {kind!r} "
                        f"(none, lz4, bz2)")
    if size > MAX_RATIO[kind] * data_len + 1024:
        raise DataError(f"{path}: chunk at byte {at} declares {size} bytes uncompressed "
                        f"from {data_len} bytes of {kind}: more than that compression "
                        f"gives")


def _length(f, at: int, size_of_file: int, path: Path, what: str) -> int:
    word = f.read(4)
    if len(word) < 4:
        raise DataError(f"{path}: truncated: the {what} length at byte {at} is cut off")
    n = struct.unpack("<I", word)[0]
    if n > size_of_file - at - 4:
        raise DataError(f"{path}: the {what} at byte {at} declares {n} bytes, the file has "
                        f"{size_of_file - at - 4} after it")
    return n


def _fields(header: bytes, path: Path, at: int) -> dict[str, bytes]:
    out: dict[str, bytes] = {}
    i = 0
    while i < len(header):
        if i + 4 > len(header):
            raise DataError(f"{path}: the record header at byte {at} ends inside a field")
        n = struct.unpack_from("<I", header, i)[0]
        field = header[i + 4:i + 4 + n]
        if n > len(header) - i - 4 or b"=" not in field:
            raise DataError(f"{path}: the record header at byte {at} has a malformed field")
        name, _, value = field.partition(b"=")
        out[name.decode("ascii", "replace")] = value
        i += 4 + n
    return out
