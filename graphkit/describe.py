"""Human-readable descriptions of cells, generated from their declarations (``inspect``)."""

from __future__ import annotations

import inspect as pyinspect
import json
from typing import Any

from graphkit.cell import Cell
from graphkit.ports import type_name

_BOUNDS = (("exclusiveMinimum", ">"), ("minimum", ">="), ("exclusiveMaximum", "<"),
           ("maximum", "<="), ("minLength", "min length"), ("maxLength", "max length"),
           ("minItems", "min items"), ("maxItems", "max items"), ("pattern", "matches"))


def param_rows(cls: type[Cell]) -> list[dict[str, str]]:
    """One row per param: name, type, default, constraints, doc."""
    schema = cls.Params.model_json_schema()
    props = schema.get("properties", {})
    required = set(schema.get("required", []))
    rows = []
    for name, field in cls.Params.model_fields.items():
        prop = props.get(name, {})
        constraints = _constraints(prop)
        rows.append({
            "name": name,
            "type": type_name(field.annotation),
            "default": "(required)" if name in required else _show(field.get_default(
                call_default_factory=True)),
            "constraints": ", ".join(constraints),
            "doc": field.description or "",
        })
    return rows


def _constraints(prop: dict[str, Any]) -> list[str]:
    out = []
    for key, label in _BOUNDS:
        if key in prop:
            out.append(f"{label} {prop[key]}")
    if "enum" in prop:
        out.append("one of " + ", ".join(map(str, prop["enum"])))
    for alt in prop.get("anyOf", []):
        out.extend(_constraints(alt))
    return out


def _show(value: Any) -> str:
    try:
        return json.dumps(value)
    except TypeError:
        return repr(value)


def describe_cell(cls: type[Cell], name: str | None = None) -> str:
    """Text like gst-inspect: summary, doc, ports with types, params with bounds."""
    lines = [f"{name or cls.name}  ({cls.__module__}.{cls.__qualname__})"]
    doc = pyinspect.getdoc(cls) or ""
    if doc:
        lines += ["", *("  " + line for line in doc.splitlines())]
    for title, ports in (("Inputs", cls.inputs), ("Outputs", cls.outputs)):
        lines += ["", f"{title}:"]
        lines += [f"  {p.describe()}" for p in ports] or ["  (none)"]
    lines += ["", "Params:"]
    rows = param_rows(cls)
    if not rows:
        lines.append("  (none)")
    for r in rows:
        bounds = f", {r['constraints']}" if r["constraints"] else ""
        lines.append(f"  {r['name']}: {r['type']} = {r['default']}{bounds}")
        if r["doc"]:
            lines.append(f"      {r['doc']}")
    return "\n".join(lines)
