"""A model database's own pose acceptance: used when trained on its models, the shipped
one with a warning naming ``graphkit models train`` when missing or stale."""

import numpy as np
import pytest

from cells import artifacts
from cells.errors import DataError
from cells.models.db import ModelDB
from cells.models.model import Model
from cells.recognition.acceptance import NAME, for_database, load_model


def _db(tmp_path) -> ModelDB:
    rng = np.random.default_rng(0)
    pts = rng.random((50, 3))
    db = ModelDB(tmp_path / "m.sqlite")
    db.add(Model("part", pts, pts / np.linalg.norm(pts, axis=1, keepdims=True)))
    return db


def _store(db: ModelDB, models_key: str) -> None:
    shipped, card = artifacts.load(NAME)
    db.store_trained(NAME, {"settings": card.settings, "models_key": models_key},
                     artifacts.dumps(shipped))


def test_a_database_without_its_own_acceptance_gets_the_shipped_one_and_a_warning(tmp_path):
    acceptance, warning = for_database(_db(tmp_path))
    assert acceptance.first is load_model().first
    assert "no pose acceptance trained on its models" in warning
    assert "graphkit models train --db" in warning


def test_a_trained_database_uses_its_own_until_its_models_change(tmp_path):
    db = _db(tmp_path)
    _store(db, db.models_key())
    acceptance, warning = for_database(db)
    assert warning is None and acceptance.first is not load_model().first
    db.add(Model("another", np.eye(3) * 0.05 + 0.01, np.eye(3)))
    _, warning = for_database(db)
    assert "stale" in warning and "graphkit models train" in warning


def test_damaged_trained_bytes_are_a_located_error(tmp_path):
    db = _db(tmp_path)
    db.store_trained(NAME, {"settings": {"reference": 0.5}, "models_key": db.models_key()},
                     b"not a skops file")
    with pytest.raises(DataError, match="m.sqlite: trained model 'pose-acceptance'.*"
                                        "graphkit models train"):
        for_database(db)
