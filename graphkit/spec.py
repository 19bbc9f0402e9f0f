"""The graph file as data: a pydantic model of the YAML, before any cell is looked up.

This layer knows the *shape* of a graph file and nothing about cells; ``graphkit schema``
prints its JSON Schema. :mod:`graphkit.build` turns a spec into a checked graph.
"""

from __future__ import annotations

import re
from typing import Any

import pydantic
from pydantic import Field

CELL_ID = r"^[A-Za-z_][A-Za-z0-9_\-]*$"
ENDPOINT = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_\-/]*)\.([A-Za-z_][A-Za-z0-9_]*)\s*$")
ARG_DECL_KEYS = {"default", "doc"}


class _Strict(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid")


class CellSpec(_Strict):
    """One entry under ``cells:`` — a cell (``cell: Type``) or an included graph (``graph:``)."""

    cell: str | None = Field(None, description="Registered cell name, e.g. VoxelGrid.")
    graph: str | None = Field(None, description="Path of a sub-graph file, relative to "
                              "this file; its cells get ids '<this id>/<inner id>'.")
    params: dict[str, Any] = Field(default_factory=dict,
                                   description="Parameters of the cell (see graphkit "
                                   "inspect). '${arg}' refers to a graph argument.")
    args: dict[str, Any] = Field(default_factory=dict,
                                 description="Arguments passed to the sub-graph.")
    discard: list[str] = Field(default_factory=list,
                               description="Outputs deliberately left unconnected "
                               "(silences the unused-output warning).")
    doc: str = Field("", description="Free text shown by graphkit viz.")

    @pydantic.model_validator(mode="after")
    def _one_kind(self) -> CellSpec:
        if (self.cell is None) == (self.graph is None):
            raise ValueError("give exactly one of 'cell' (a cell name) or 'graph' "
                             "(a sub-graph file)")
        if self.graph is not None and self.params:
            raise ValueError("a sub-graph takes 'args', not 'params'")
        if self.cell is not None and self.args:
            raise ValueError("a cell takes 'params', not 'args'")
        return self


class GraphSpec(_Strict):
    """A whole graph file."""

    graph: str | None = Field(None, description="Name of the graph (default: file name).")
    doc: str = Field("", description="What the graph does.")
    args: dict[str, Any] = Field(
        default_factory=dict,
        description="Graph arguments: 'name: default' or 'name: {default: v, doc: text}' "
                    "('{doc: text}' alone declares a required argument). Referenced as "
                    "'${name}' in params; set with --arg name=value.")
    inputs: dict[str, str | list[str]] = Field(
        default_factory=dict, description="Exposed inputs of a sub-graph: name -> "
        "'cell.port' or a list of them (fan-out).")
    outputs: dict[str, str] = Field(default_factory=dict,
                                    description="Exposed outputs of a sub-graph: name -> "
                                    "'cell.port'.")
    cells: dict[str, CellSpec] = Field(description="Cells by id.")
    connections: list[str] = Field(
        default_factory=list,
        description="'src.port -> dst.port' or 'src.port -> [a.in, b.in]' (fan-out).")

    @pydantic.field_validator("cells")
    @classmethod
    def _ids(cls, cells: dict[str, CellSpec]) -> dict[str, CellSpec]:
        for cid in cells:
            if not re.match(CELL_ID, str(cid)):
                raise ValueError(f"cell id '{cid}' must start with a letter or '_' and hold "
                                 "only letters, digits, '_' and '-'")
        return cells


def split_arg_decl(value: Any) -> tuple[bool, Any, str]:
    """Interpret one ``args:`` entry: (has_default, default, doc)."""
    if isinstance(value, dict) and value and set(value) <= ARG_DECL_KEYS:
        return "default" in value, value.get("default"), str(value.get("doc", ""))
    return True, value, ""


def json_schema(cell_params: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """JSON Schema of graph files; with ``cell_params`` (name → params schema), cell names
    are enumerated and each cell's params are described for editor completion."""
    schema = GraphSpec.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "graphkit graph file"
    if cell_params:
        cell_def = schema["$defs"]["CellSpec"]
        cell_def["properties"]["cell"] = {
            "anyOf": [{"enum": sorted(cell_params)}, {"type": "null"}],
            "description": cell_def["properties"]["cell"].get("description", "")}
        rules = []
        for name, params_schema in sorted(cell_params.items()):
            params_schema = dict(params_schema)
            defs = params_schema.pop("$defs", None)
            for key, value in (defs or {}).items():  # refs are '#/$defs/..': keep them valid
                schema["$defs"].setdefault(key, value)
            rules.append({"if": {"properties": {"cell": {"const": name}},
                                 "required": ["cell"]},
                          "then": {"properties": {"params": params_schema}}})
        cell_def["allOf"] = rules
    return schema

