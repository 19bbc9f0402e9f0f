"""Trained models kept on disk between runs: a pickle per name and key under
``$GRAPHKIT_CACHE`` (default ``$XDG_CACHE_HOME/graphkit`` or ``~/.cache/graphkit``).

The key hashes what shaped the model (training settings, the scikit-learn version, the
source of the modules that make the training data), so a change to any of them trains
again instead of reading a stale model. A damaged or foreign file is trained again too.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import sys
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

_LOADED: dict[str, Any] = {}
ROOT = Path(__file__).resolve().parent  # the cells package


def cache_dir() -> Path:
    """Where trained models are kept: ``$GRAPHKIT_CACHE``, else ``$XDG_CACHE_HOME`` or
    ``~/.cache``, then ``graphkit``."""
    if os.environ.get("GRAPHKIT_CACHE"):
        return Path(os.environ["GRAPHKIT_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "graphkit"


def model_key(settings: Any, sources: Iterable[str]) -> str:
    """16 hex digits over ``repr(settings)``, the scikit-learn version and the bytes of
    ``sources`` (paths relative to the cells package)."""
    import sklearn
    digest = hashlib.sha256(repr((settings, sklearn.__version__)).encode())
    for name in sources:
        digest.update((ROOT / name).read_bytes())
    return digest.hexdigest()[:16]


def cached_model(name: str, key: str, train: Callable[[], Any], note: str,
                 quiet: bool = False) -> Any:
    """The model ``name``-``key``: from this process, else the cache, else ``train()``
    (and cached; ``note`` goes to stderr first, as training takes a while)."""
    full = f"{name}-{key}"
    if full in _LOADED:
        return _LOADED[full]
    path = cache_dir() / f"{full}.pkl"
    model = None
    if path.exists():
        try:
            with path.open("rb") as f:
                model = pickle.load(f)
        except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError):
            model = None  # a damaged or foreign cache file: train again
    if model is None:
        if not quiet:
            print(f"graphkit: {note} (once; cached in {path.parent})", file=sys.stderr)
        model = train()
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile("wb", dir=path.parent, delete=False) as f:
            pickle.dump(model, f)
        os.replace(f.name, path)
    _LOADED[full] = model
    return model


def fit_trees(x: Any, y: Any, iterations: int, leaves: int, learning_rate: float) -> Any:
    """scikit-learn's ``HistGradientBoostingClassifier`` (Ke et al. 2017's histogram
    boosting) fitted to features ``x`` (N, F) and labels ``y`` (N,), seeded."""
    from sklearn.ensemble import HistGradientBoostingClassifier
    return HistGradientBoostingClassifier(
        max_iter=iterations, max_leaf_nodes=leaves, learning_rate=learning_rate,
        random_state=0).fit(x, y)
