"""Trained models shipped with the package: each is a skops file of scikit-learn trees
(a safe format: no pickle, only the types listed below are rebuilt) beside a JSON card
saying what it was trained on, how, and how well it did on held-out simulated data.

``tools/train_models.py NAME`` writes them into ``cells/trained/``; runs and tests only
read them. A card's ``data_key`` hashes the training settings and the source of every
module that shapes the training data, so a test can tell when the code has moved on from
what a model was trained on ("stale: retrain with …").
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from cells.errors import DataError

FORMAT = 1
TRAINED = Path(__file__).resolve().parent / "trained"
CELLS = Path(__file__).resolve().parent
# beyond skops' own trusted types, the only type a shipped model file may contain (the
# trees of scikit-learn's gradient boosting)
TRUSTED_TYPES = ("sklearn.ensemble._hist_gradient_boosting.predictor.TreePredictor",)
_LOADED: dict[tuple[str, str], tuple[Any, Card]] = {}


class StaleModel(DataError):
    """A shipped model was trained on other code or settings than the current ones."""


@dataclass
class Card:
    """What one shipped model is: ``settings`` it was trained with, ``data_key`` over those
    settings and the sources that shaped its data, the versions and commit it was made
    with, and ``scores`` on simulated data held out from training."""

    name: str
    settings: dict[str, Any]
    data_key: str
    retrain: str  # the command that makes it again
    scores: dict[str, Any] = field(default_factory=dict)
    trained_on: str = ""
    models_key: str = ""  # of a model database's models (ModelDB.models_key), if any
    sklearn: str = ""
    commit: str = ""
    format: int = FORMAT

    @classmethod
    def read(cls, path: Path) -> Card:
        try:
            data = json.loads(path.read_text())
            return cls(**data)
        except (OSError, ValueError, TypeError) as e:
            raise DataError(f"{path}: not a model card ({e})") from e


def source_path(name: str) -> Path:
    """A training source named relative to the cells package; ``graphs/NAME`` is a
    shipped graph file."""
    if name.startswith("graphs/"):
        return Path(str(resources.files("cells.graphs").joinpath(name.split("/", 1)[1])))
    return CELLS / name


def data_key(settings: Mapping[str, Any], sources: Iterable[str]) -> str:
    """16 hex digits over the settings (as sorted JSON) and the code of ``sources``: of a
    Python module its syntax tree without docstrings, of a graph file its data (neither
    comments nor docstrings shape the training data, so editing them leaves a model
    fresh)."""
    import yaml
    digest = hashlib.sha256(json.dumps(dict(settings), sort_keys=True).encode())
    for name in sources:
        digest.update(name.encode())
        data = source_path(name).read_bytes()
        if name.endswith(".yaml"):
            data = json.dumps(yaml.safe_load(data), sort_keys=True).encode()
        elif name.endswith(".py"):
            data = _code(data, name).encode()
        digest.update(data)
    return digest.hexdigest()[:16]


def _code(source: bytes, name: str) -> str:
    """The syntax tree of a module's ``source`` with its docstrings left out, dumped."""
    import ast
    tree = ast.parse(source, name)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef |
                      ast.AsyncFunctionDef) and body and isinstance(body[0], ast.Expr) \
                and isinstance(body[0].value, ast.Constant) and \
                isinstance(body[0].value.value, str):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree)


def _paths(name: str, folder: Path) -> tuple[Path, Path]:
    return folder / f"{name}.skops", folder / f"{name}.json"


def stamp(card: Card) -> Card:
    """The card with the scikit-learn version and the current commit filled in."""
    import sklearn
    card.sklearn, card.commit = sklearn.__version__, _commit()
    return card


def dumps(model: Any) -> bytes:
    """``model`` (an estimator or a dict of them) as skops bytes (compressed)."""
    import zipfile

    import skops.io as sio
    return sio.dumps(model, compression=zipfile.ZIP_DEFLATED, compresslevel=9)


def loads(data: bytes, where: str, again: str) -> Any:
    """The trees in skops bytes ``data``; a ``DataError`` naming ``where`` and the
    command ``again`` that makes them when the bytes are damaged or hold other types."""
    import skops.io as sio
    try:
        untrusted = set(sio.get_untrusted_types(data=data)) - set(TRUSTED_TYPES)
        model = None if untrusted else sio.loads(data, trusted=list(TRUSTED_TYPES))
    except Exception as e:  # skops raises many kinds on damaged bytes
        raise DataError(f"{where}: not a readable trained model ({e}); make it "
                        f"again with `{again}`") from e
    if untrusted:
        raise DataError(f"{where}: holds types a trained model may not "
                        f"({', '.join(sorted(untrusted))}); make it again with `{again}`")
    return model


def save(name: str, model: Any, card: Card, folder: Path = TRAINED) -> Path:
    """Write ``model`` (an estimator or a dict of them) and its card, each atomically;
    the card gains the scikit-learn version and the current commit."""

    folder.mkdir(parents=True, exist_ok=True)
    stamp(card)
    model_path, card_path = _paths(name, folder)
    for path, data in ((model_path, dumps(model)),
                       (card_path, (json.dumps(asdict(card), indent=2) + "\n").encode())):
        with tempfile.NamedTemporaryFile("wb", dir=folder, delete=False) as f:
            f.write(data)
        os.chmod(f.name, 0o644)  # package data: readable by every user
        os.replace(f.name, path)
    _LOADED.pop((name, str(folder)), None)
    return model_path


def load(name: str, folder: Path = TRAINED) -> tuple[Any, Card]:
    """The shipped model ``name`` and its card (read once per process). A missing or
    damaged file, or one holding types other than the trees', is a ``DataError`` that
    says how to make it again."""
    cached = _LOADED.get((name, str(folder)))
    if cached is not None:
        return cached
    model_path, card_path = _paths(name, folder)
    card = Card.read(card_path) if card_path.exists() else None
    again = card.retrain if card else f"python tools/train_models.py {name}"
    if card is None or not model_path.exists():
        raise DataError(f"{model_path}: the trained model is missing; make it with "
                        f"`{again}`")
    model = loads(model_path.read_bytes(), str(model_path), again)
    _LOADED[(name, str(folder))] = (model, card)
    return model, card


def check_fresh(card: Card, key: str) -> None:
    """Raise ``StaleModel`` when the card's data key is not ``key`` (the current one)."""
    if card.data_key != key:
        raise StaleModel(f"stale: the shipped {card.name} was trained on data of key "
                         f"{card.data_key}, the current code and settings give {key}; "
                         f"retrain with `{card.retrain}`")


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=CELLS,
                              capture_output=True, text=True, timeout=10,
                              check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def fit_trees(x: Any, y: Any, iterations: int, leaves: int, learning_rate: float) -> Any:
    """scikit-learn's ``HistGradientBoostingClassifier`` (Ke et al. 2017's histogram
    boosting) fitted to features ``x`` (N, F) and labels ``y`` (N,), seeded, on one
    thread: its histograms are summed in parallel, in an order that may depend on the
    threads, and the trees must depend on the data alone. A feature unknown (NaN) in
    every row — the other-model colour cues of a database of one model — is given a
    constant, which no tree splits on (scikit-learn cannot bin a column of NaN alone)."""
    import numpy as np
    from sklearn.ensemble import HistGradientBoostingClassifier
    from threadpoolctl import threadpool_limits
    x = np.asarray(x, float)
    unknown = np.isnan(x).all(axis=0) if len(x) else np.zeros(x.shape[1:], bool)
    if unknown.any():
        x = x.copy()
        x[:, unknown] = 0.0
    with threadpool_limits(limits=1):
        return HistGradientBoostingClassifier(
            max_iter=iterations, max_leaf_nodes=leaves, learning_rate=learning_rate,
            random_state=0).fit(x, y)
