"""Model sets by name, ``sim:NAME`` in a ``ModelLibrary``'s ``db`` param: functions
``(resolution) -> list[Model]`` registered in the ``cells.model_sets`` entry-point group
(the simulator's parts: ``sim:bin_parts``). A package can add its own the same way."""

from __future__ import annotations

from importlib.metadata import entry_points

from cells.models.model import Model

GROUP = "cells.model_sets"


def model_set_names() -> list[str]:
    """The registered names (``sim:bin_parts`` …)."""
    return sorted(ep.name for ep in entry_points(group=GROUP))


def named_model_set(name: str, resolution: float) -> list[Model]:
    """The models of the set ``name``, sampled at ``resolution`` metres; a ``KeyError``
    listing the registered names when there is none by that name."""
    for ep in entry_points(group=GROUP, name=name):
        return ep.load()(resolution)
    raise KeyError(f"no model set '{name}'; registered: {', '.join(model_set_names())}")
