"""The model database: one SQLite file holding models, their precomputed features, and
what was trained on them.

Schema version 2 (``PRAGMA user_version``):

- ``models(name PRIMARY KEY, source, symmetric, diameter, added, points BLOB, mesh BLOB)``
  — points and normals as an NPZ blob; the surface it was sampled from (vertices and
  triangles, metres), when it came from a mesh;
- ``features(model, kind, params, data BLOB)`` — keypoints and descriptors of a model
  for one keypoint/descriptor kind and its params (JSON, sorted keys), computed on first
  use and reused by every later run with the same settings;
- ``trained(name PRIMARY KEY, card, data BLOB)`` — a model trained on simulated scenes of
  this database's models (``graphkit models train``): its card (JSON: settings, the
  ``models_key`` it was trained on, scores on held-out scenes) and its skops bytes.

A version-1 file gains the new column and table when opened. A database written by a
newer graphkit (higher version) is refused with a clear error.
"""

from __future__ import annotations

import hashlib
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
from cells.types import Mesh
from graphkit.errors import InputError

SCHEMA_VERSION = 2
_SCHEMA = """
CREATE TABLE IF NOT EXISTS models (
    name TEXT PRIMARY KEY, source TEXT NOT NULL, symmetric INTEGER NOT NULL,
    diameter REAL NOT NULL, added REAL NOT NULL, points BLOB NOT NULL, mesh BLOB);
CREATE TABLE IF NOT EXISTS features (
    model TEXT NOT NULL REFERENCES models(name) ON DELETE CASCADE, kind TEXT NOT NULL,
    params TEXT NOT NULL, data BLOB NOT NULL, PRIMARY KEY (model, kind, params));
CREATE TABLE IF NOT EXISTS trained (
    name TEXT PRIMARY KEY, card TEXT NOT NULL, data BLOB NOT NULL);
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
        try:
            with self._write():
                if "models" in tables and version < 2:  # version 1: no meshes yet
                    self.conn.execute("ALTER TABLE models ADD COLUMN mesh BLOB")
                self.conn.executescript(_SCHEMA)
                self.conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
        except sqlite3.DatabaseError as err:
            raise ModelDBError(f"{self.path}: not a usable model database ({err})") from None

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
            mesh = None if model.mesh is None else _pack(
                {"vertices": model.mesh.vertices, "triangles": model.mesh.triangles})
            self.conn.execute(
                "INSERT INTO models (name, source, symmetric, diameter, added, points, "
                "mesh) VALUES (?, ?, ?, ?, ?, ?, ?)",
                (model.name, model.source, int(model.symmetric), model.diameter, time.time(),
                 _pack({"points": model.points, "normals": model.normals}), mesh))

    def names(self) -> list[str]:
        return [r[0] for r in self.conn.execute("SELECT name FROM models ORDER BY name")]

    def get(self, name: str) -> Model:
        row = self.conn.execute("SELECT name, source, symmetric, diameter, points, mesh "
                                "FROM models WHERE name = ?", (name,)).fetchone()
        if row is None:
            from graphkit.errors import did_you_mean
            raise ModelDBError(f"{self.path}: no model '{name}'"
                               f"{did_you_mean(name, self.names())} (models: "
                               f"{', '.join(self.names()) or 'none'})")
        arrays = _unpack(row[4])
        mesh = None
        if row[5] is not None:
            m = _unpack(row[5])
            mesh = Mesh(m["vertices"], m["triangles"])
        return Model(row[0], arrays["points"], arrays["normals"], row[3], bool(row[2]),
                     row[1], mesh=mesh)

    def models_key(self) -> str:
        """16 hex digits over every model (name, symmetry, points, normals and mesh): what
        a trained model was trained on, so a changed database tells it is stale."""
        digest = hashlib.sha256()
        for row in self.conn.execute("SELECT name, symmetric, points, mesh FROM models "
                                     "ORDER BY name"):
            for part in row:
                digest.update(repr(part).encode() if not isinstance(part, bytes) else part)
        return digest.hexdigest()[:16]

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
                "mesh_triangles": 0 if model.mesh is None else len(model.mesh.triangles),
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

    # -- trained models -------------------------------------------------------------------------
    def store_trained(self, name: str, card: dict[str, Any], data: bytes) -> None:
        """Keep a trained model (skops bytes) and its card under ``name``."""
        with self._write():
            self.conn.execute("INSERT OR REPLACE INTO trained VALUES (?, ?, ?)",
                              (name, json.dumps(card, sort_keys=True), data))

    def trained_on_these(self, card: dict[str, Any]) -> bool:
        """Whether a trained model's ``card`` was trained on the models the database holds
        now (its ``models_key``): otherwise it is stale."""
        return card.get("models_key") == self.models_key()

    def trained(self, name: str) -> tuple[dict[str, Any], bytes] | None:
        """The card and skops bytes of the trained model ``name``, or None."""
        row = self.conn.execute("SELECT card, data FROM trained WHERE name = ?",
                                (name,)).fetchone()
        if row is None:
            return None
        try:
            return json.loads(row[0]), row[1]
        except ValueError as err:
            raise ModelDBError(f"{self.path}: the card of trained model '{name}' is not "
                               f"JSON ({err}); train again with 'graphkit models train "
                               f"--db {self.path}'") from None
