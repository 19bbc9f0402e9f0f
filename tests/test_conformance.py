"""Every registered cell — framework built-ins and the cell library — passes check_cell:
its declarations, and its behaviour on example inputs (its own ``examples()``, else the
inputs its shipped graphs give it, recorded from one simulated frame of each)."""

import ast
import inspect
import pkgutil

import pytest

import cells
import cells.testing  # registers the cell library's checks and examples
from graphkit import Cell
from graphkit.registry import default_registry
from graphkit.testing import check_cell, examples_for
from tests.conftest import REPO

REGISTERED = default_registry().names()


@pytest.mark.parametrize("name", REGISTERED)
def test_registered_cell_conforms(name):
    cls = default_registry().get(name)
    assert examples_for(cls), f"{name}: no example inputs (give it examples(), or use it " \
                              "in a shipped graph)"
    check_cell(cls)


def _library_cells() -> list[type[Cell]]:
    found = []
    for mod in pkgutil.walk_packages(cells.__path__, "cells."):
        module = __import__(mod.name, fromlist=["_"])
        for _, obj in inspect.getmembers(module, inspect.isclass):
            if (issubclass(obj, Cell) and obj.__module__ == module.__name__
                    and not obj.abstract):
                found.append(obj)
    return found


def test_project_cells_are_registered():
    found = {cls.name for cls in _library_cells()}
    assert found <= set(REGISTERED), found - set(REGISTERED)


def test_no_cell_starts_itself():
    """``start()`` is the scheduler's to call, once a run, before ``process``: no cell
    calls it from its constructor or lazily from ``process``."""
    offenders = []
    for path in sorted((REPO / "cells").rglob("*.py")) + sorted((REPO / "graphkit").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef) and node.name in ("__init__", "process"):
                for call in ast.walk(node):
                    if (isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute)
                            and call.func.attr == "start"
                            and isinstance(call.func.value, ast.Name)
                            and call.func.value.id == "self"):
                        offenders.append(f"{path.relative_to(REPO)}:{call.lineno} "
                                         f"({node.name})")
    assert offenders == []
