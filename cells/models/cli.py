"""``graphkit models add|list|show|remove``: manage a model database (a plugin command of
the graphkit CLI, registered through the ``graphkit.commands`` entry-point group)."""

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
    for p in cmds.choices.values():
        p.add_argument("--db", required=True, metavar="FILE.sqlite",
                       help="the model database (created by 'add' when missing)")
    models.set_defaults(handler=run)


def run(opts: argparse.Namespace) -> int:
    from cells.errors import DataError
    from cells.models.db import ModelDB, ModelDBError
    from cells.models.model import load_model_file
    if not opts.models_command:
        raise UsageError("say what to do: graphkit models add|list|show|remove")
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
