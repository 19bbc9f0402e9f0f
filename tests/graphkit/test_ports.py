"""The static type rule that connection checking uses."""

from typing import Any

import numpy as np
import pytest

from graphkit.ports import Input, Output, type_fits, type_name


class Base: ...


class Derived(Base): ...


@pytest.mark.parametrize("src,dst", [
    (int, int), (int, float), (bool, int), (Derived, Base), (Any, int), (int, Any),
    (int, int | None), (Derived | Base, Base), (list[int], list[float]), (list[int], list),
    (np.ndarray, np.ndarray), (tuple[int, int], tuple[int, ...]), (dict[str, int], dict),
])
def test_type_fits_accepts_compatible(src, dst):
    assert type_fits(src, dst)


@pytest.mark.parametrize("src,dst", [
    (float, int), (Base, Derived), (int | None, int), (str, int), (list, list[int]),
    (list[str], list[int]), (None.__class__, int), (dict[str, int], dict[str, str]),
])
def test_type_fits_refuses_incompatible(src, dst):
    assert not type_fits(src, dst)


def test_type_name_is_readable():
    assert type_name(int | None) == "int | None"
    assert type_name(list[float]) == "list[float]"
    assert type_name(Any) == "Any"
    assert type_name(np.ndarray) == "ndarray"


def test_input_with_default_is_optional():
    assert Input("x", int).required
    port = Input("x", int, default=3)
    assert not port.required and port.default == 3
    assert "optional, default=3" in port.describe()
    assert Output("y", int, "the y").describe() == "y: int — the y"
