"""Train the shipped models and write them into ``cells/trained/`` (a skops file of trees
and a JSON card each: settings, data key, scores on held-out simulated data).

    python tools/train_models.py boundary-classifier   # about 2 minutes
    python tools/train_models.py pose-acceptance       # about 8 minutes
    python tools/train_models.py all
    python tools/train_models.py --check               # is each shipped model fresh?

Nothing else trains: runs and tests read these files. ``--check`` exits 1 when a shipped
model's data key no longer matches the code and settings (it is stale). ``--json`` ends
with one JSON object: per model, its card (or its freshness with ``--check``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from cells import artifacts
from cells.errors import DataError
from graphkit.progress import progress


def _trainers() -> dict[str, Any]:
    from cells.binpicking import training as acceptance
    from cells.occlusion import training as boundary
    return {"boundary-classifier": boundary, "pose-acceptance": acceptance}


def _steps(module: Any) -> tuple[int, str]:
    if module.__name__ == "cells.binpicking.training":
        s = module.AcceptanceSettings()
        return s.scenes + s.held_out, "bins"
    return module.TrainingSettings().scenes, "scenes"


def check(names: list[str]) -> dict[str, Any]:
    """Per model: fresh or stale (with the keys), or missing."""
    out = {}
    for name in names:
        module = _trainers()[name]
        try:
            _, card = artifacts.load(name)
            artifacts.check_fresh(card, module.data_key())
            out[name] = {"fresh": True, "data_key": card.data_key}
        except DataError as err:
            out[name] = {"fresh": False, "problem": str(err)}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("models", nargs="*", help="boundary-classifier, pose-acceptance or all")
    ap.add_argument("--check", action="store_true", help="report freshness, train nothing")
    ap.add_argument("--out", type=Path, default=artifacts.TRAINED,
                    help="folder to write into (default: the package's cells/trained)")
    ap.add_argument("-q", "--quiet", action="store_true")
    ap.add_argument("--json", action="store_true")
    opts = ap.parse_args(argv)
    known = list(_trainers())
    names = known if opts.check and not opts.models else (
        known if "all" in opts.models else opts.models)
    unknown = [n for n in names if n not in known]
    if unknown or not names:
        ap.error(f"name models to train: {', '.join(known)} or all"
                 + (f" (unknown: {', '.join(unknown)})" if unknown else ""))
    if opts.check:
        result = check(names)
        for name, r in result.items():
            print(f"{name}: " + ("fresh" if r["fresh"] else r["problem"]))
        if opts.json:
            print(json.dumps(result))
        return 0 if all(r["fresh"] for r in result.values()) else 1
    result: dict[str, Any] = {}
    for name in names:
        module = _trainers()[name]
        total, unit = _steps(module)
        start = time.perf_counter()
        with progress(total, f"{name}: {unit}", opts.quiet) as step:
            model, card = module.train(progress=step)
        path = artifacts.save(name, model, card, opts.out)
        seconds = time.perf_counter() - start
        if not opts.quiet:
            print(f"{name}: {path} ({path.stat().st_size / 1e6:.2f} MB) in {seconds:.0f} s; "
                  f"held out: {json.dumps(card.scores)}", file=sys.stderr)
        result[name] = {"path": str(path), "seconds": round(seconds, 1),
                        "data_key": card.data_key, "scores": card.scores}
    if opts.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
