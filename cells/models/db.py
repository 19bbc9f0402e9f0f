"""The model database: one SQLite file holding models and their precomputed features.

Schema version 1 (``PRAGMA user_version``):

- ``models(name PRIMARY KEY, source, symmetric, diameter, added, points BLOB)`` — points
  and normals as an NPZ blob;
- ``features(model, kind, params, data BLOB)`` — keypoints and descriptors of a model
  for one keypoint/descriptor kind and its params (JSON, sorted keys), computed on first
  use and reused by every later run with the same settings.

A database written by a newer graphkit (higher version) is refused with a clear error.
"""

from __future__ import annotations

import io
import json
import sqlite3
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from cells.models.model import Model
from graphkit.errors import InputError

SCHEMA_VERSION = 1
_SCHEMA = """
CREATE TABLE IF NOT EXISTS models (
    name TEXT PRIMARY KEY, source TEXT NOT NULL, symmetric INTEGER NOT NULL,
    diameter REAL NOT NULL, added REAL NOT NULL, points BLOB NOT NULL);
CREATE TABLE IF NOT EXISTS features (
    model TEXT NOT NULL REFERENCES models(name) ON DELETE CASCADE, kind TEXT NOT NULL,
    params TEXT NOT NULL, data BLOB NOT NULL, PRIMARY KEY (model, kind, params));
"""


class ModelDBError(InputError, ValueError):
    """A model database that cannot be used: wrong file, newer schema, unknown model (bad
    input: a run it stops exits 2)."""


def _pack(arrays: dict[str, np.ndarray]) -> bytes:
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


def _unpack(blob: bytes) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(blob), allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


class ModelDB:
    """Open (or create) the database at ``path``."""

    def __init__(self, path: str | Path, create: bool = True):
        self.path = Path(path)
        if not create and not self.path.is_file():
            from cells.models.sets import model_set_names
            sets = model_set_names()
            hint = (f"; or a model set: {', '.join(sets)}" if ":" in str(path) and sets
                    else "")
            raise ModelDBError(f"{self.path}: no model database (create one with "
                               f"'graphkit models add NAME FILE --db {self.path}'){hint}")
        try:
            self.conn = sqlite3.connect(str(self.path), check_same_thread=False)
            version = self.conn.execute("PRAGMA user_version").fetchone()[0]
            tables = {r[0] for r in self.conn.execute(
                "SELECT name FROM sqlite_master WHERE type='table'")}
        except sqlite3.DatabaseError as err:
            raise ModelDBError(f"{self.path}: not a model database ({err})") from None
        if version > SCHEMA_VERSION:
            raise ModelDBError(f"{self.path}: schema version {version} is newer than this "
                               f"graphkit's ({SCHEMA_VERSION}); upgrade graphkit")
        if tables and "models" not in tables:
            raise ModelDBError(f"{self.path}: an SQLite file, but not a model database "
                               f"(tables: {', '.join(sorted(tables))})")
        self.conn.execute("PRAGMA foreign_keys = ON")
        with self._write():
            self.conn.executescript(_SCHEMA)
            self.conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")

    @contextmanager
    def _write(self) -> Iterator[None]:
        with self.conn:
            yield

    def close(self) -> None:
        self.conn.close()

    # -- models ---------------------------------------------------------------------------------
    def add(self, model: Model, replace: bool = False) -> None:
        if not replace and model.name in self.names():
            raise ModelDBError(f"{self.path}: model '{model.name}' exists (remove it first, "
                               "or add with --replace)")
        with self._write():
            self.conn.execute("DELETE FROM models WHERE name = ?", (model.name,))
            self.conn.execute(
                "INSERT INTO models VALUES (?, ?, ?, ?, ?, ?)",
                (model.name, model.source, int(model.symmetric), model.diameter, time.time(),
                 _pack({"points": model.points, "normals": model.normals})))

    def names(self) -> list[str]:
        return [r[0] for r in self.conn.execute("SELECT name FROM models ORDER BY name")]

    def get(self, name: str) -> Model:
        row = self.conn.execute("SELECT name, source, symmetric, diameter, points FROM "
                                "models WHERE name = ?", (name,)).fetchone()
        if row is None:
            from graphkit.errors import did_you_mean
            raise ModelDBError(f"{self.path}: no model '{name}'"
                               f"{did_you_mean(name, self.names())} (models: "
                               f"{', '.join(self.names()) or 'none'})")
        arrays = _unpack(row[4])
        return Model(row[0], arrays["points"], arrays["normals"], row[3], bool(row[2]),
                     row[1])

    def remove(self, name: str) -> None:
        self.get(name)  # a clear error when it is not there
        with self._write():
            self.conn.execute("DELETE FROM models WHERE name = ?", (name,))

    def info(self, name: str) -> dict[str, Any]:
        model = self.get(name)
        row = self.conn.execute("SELECT added FROM models WHERE name = ?", (name,)).fetchone()
        feats = [{"kind": k, "params": json.loads(p), "bytes": n} for k, p, n in
                 self.conn.execute("SELECT kind, params, length(data) FROM features WHERE "
                                   "model = ? ORDER BY kind", (name,))]
        return {"name": name, "source": model.source, "points": len(model.points),
                "diameter_m": model.diameter, "symmetric": model.symmetric,
                "added": time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(row[0])),
                "extent_m": np.ptp(model.points, axis=0).round(4).tolist(),
                "features": feats}

    # -- features -------------------------------------------------------------------------------
    def features(self, model: str, kind: str, params: dict[str, Any]
                 ) -> dict[str, np.ndarray] | None:
        row = self.conn.execute("SELECT data FROM features WHERE model = ? AND kind = ? AND "
                                "params = ?", (model, kind, json.dumps(params, sort_keys=True))
                                ).fetchone()
        return None if row is None else _unpack(row[0])

    def store_features(self, model: str, kind: str, params: dict[str, Any],
                       arrays: dict[str, np.ndarray]) -> None:
        with self._write():
            self.conn.execute("INSERT OR REPLACE INTO features VALUES (?, ?, ?, ?)",
                              (model, kind, json.dumps(params, sort_keys=True),
                               _pack(arrays)))
