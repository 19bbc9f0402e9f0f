"""``graphkit models add|list|show|remove|train``: manage a model database, and train the
pose acceptance on simulated bins of its models (a plugin command of the graphkit CLI,
registered through the ``graphkit.commands`` entry-point group)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from graphkit.errors import UsageError


def register(sub: Any) -> None:
    models = sub.add_parser("models", help="manage a model database for recognition")
    cmds = models.add_subparsers(dest="models_command", parser_class=type(models))
    add = cmds.add_parser("add", help="add a model from a mesh (STL/OBJ/PLY) or cloud (PCD)")
    add.add_argument("name")
    add.add_argument("file")
    add.add_argument("--units", default="m", choices=("m", "cm", "mm", "in"),
                     help="units of the file (default m)")
    add.add_argument("--resolution", type=float, default=0.003, metavar="M",
                     help="surface sampling, metres (default 0.003: a Kinect at ~1 m)")
    add.add_argument("--symmetric", action="store_true",
                     help="judge its poses up to symmetry (ADD-S)")
    add.add_argument("--replace", action="store_true", help="replace a model of that name")
    for name, text in (("list", "list the models"), ("show", "describe one model"),
                       ("remove", "remove a model and its features")):
        p = cmds.add_parser(name, help=text)
        if name != "list":
            p.add_argument("name")
    train = cmds.add_parser("train", help="train the pose acceptance on simulated bins of "
                            "the database's models, and keep it in the database")
    train.add_argument("--scenes", type=int, default=None, metavar="N",
                       help="simulated bins to train on (default 180)")
    train.add_argument("--held-out", type=int, default=None, metavar="N",
                       help="held-out bins scored for the card (default 20)")
    train.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    for p in cmds.choices.values():
        p.add_argument("--db", required=True, metavar="FILE.sqlite",
                       help="the model database (created by 'add' when missing)")
    models.set_defaults(handler=run)


def run(opts: argparse.Namespace) -> int:
    from cells.errors import DataError
    from cells.models.db import ModelDB, ModelDBError
    from cells.models.model import load_model_file
    if not opts.models_command:
        raise UsageError("say what to do: graphkit models add|list|show|remove|train")
    if opts.models_command == "train":
        return _train(opts)
    try:
        db = ModelDB(opts.db, create=opts.models_command == "add")
        try:
            if opts.models_command == "add":
                if opts.resolution <= 0:
                    raise UsageError(f"--resolution must be > 0; got {opts.resolution}")
                model = load_model_file(opts.name, opts.file, opts.units, opts.resolution,
                                        opts.symmetric)
                db.add(model, replace=opts.replace)
                print(f"added '{model.name}' to {opts.db}: {len(model.points)} points, "
                      f"diameter {model.diameter:.3f} m")
            elif opts.models_command == "list":
                for name in db.names():
                    info = db.info(name)
                    print(f"{name}  {info['points']} points  diameter "
                          f"{info['diameter_m']:.3f} m  {info['source']}")
                print(_trained_line(db))
            elif opts.models_command == "show":
                print(json.dumps(db.info(opts.name), indent=1))
            else:
                db.remove(opts.name)
                print(f"removed '{opts.name}' from {opts.db}")
        finally:
            db.close()
    except (ModelDBError, DataError, FileNotFoundError, ValueError) as err:
        raise UsageError(str(err)) from err
    return 0


def _trained_line(db: Any) -> str:
    """What the database's pose acceptance is: trained on its models, stale, or none."""
    from cells.recognition.acceptance import NAME
    found = db.trained(NAME)
    if found is None:
        return f"pose acceptance: not trained (graphkit models train --db {db.path})"
    card = found[0]
    fresh = db.trained_on_these(card)
    scores = card.get("scores", {})
    return (f"pose acceptance: {'trained' if fresh else 'STALE (its models changed)'} on "
            f"{card.get('trained_on', '?')}; held-out AUC "
            f"{scores.get('auc_both_stages', '?')}")


def _train(opts: argparse.Namespace) -> int:
    """Train and store the database's pose acceptance, with a progress bar."""
    from dataclasses import replace

    from cells.binpicking import training
    from cells.errors import DataError
    from cells.models.db import ModelDB, ModelDBError
    from graphkit.progress import progress
    settings = training.AcceptanceSettings()
    for name, value in (("scenes", opts.scenes), ("held_out", opts.held_out)):
        if value is not None:
            if value < 2:
                raise UsageError(f"--{name.replace('_', '-')} must be at least 2; got "
                                 f"{value}")
            settings = replace(settings, **{name: value})
    try:
        ModelDB(opts.db, create=False).close()  # a clear error before any work
        with progress(settings.scenes + settings.held_out, "simulated bins",
                      opts.quiet) as step:
            card = training.train_database(opts.db, settings, step)
    except (ModelDBError, DataError) as err:
        raise UsageError(str(err)) from err
    scores = card.scores
    print(f"trained the pose acceptance of {opts.db} on {card.trained_on}; on "
          f"{scores['bins']}: ROC AUC {scores['auc_both_stages']} (the score alone "
          f"{scores['auc_score']})")
    return 0
