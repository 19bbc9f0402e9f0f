"""Every registered cell — framework built-ins and the cell library — passes check_cell."""

import pytest

import cells.testing  # noqa: F401 - registers the cell library's own checks
from graphkit.registry import default_registry
from graphkit.testing import check_cell

REGISTERED = default_registry().names()


@pytest.mark.parametrize("name", REGISTERED)
def test_registered_cell_conforms(name):
    check_cell(default_registry().get(name))


def test_project_cells_are_registered():
    import inspect
    import pkgutil

    import cells
    from graphkit import Cell
    found = set()
    for mod in pkgutil.walk_packages(cells.__path__, "cells."):
        module = __import__(mod.name, fromlist=["_"])
        for _, obj in inspect.getmembers(module, inspect.isclass):
            if (issubclass(obj, Cell) and obj.__module__ == module.__name__
                    and not obj.abstract):
                found.add(obj.name)
    assert found <= set(REGISTERED), found - set(REGISTERED)
