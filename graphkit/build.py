"""Load a graph file into a checked :class:`~graphkit.graph.Graph`, reporting every problem.

Steps: parse YAML (safe, located) → validate the file's shape (:mod:`graphkit.spec`) →
resolve graph arguments (``${name}``, ``--arg``) → apply ``--set`` overrides → look cells up
in the registry and validate their params → expand included sub-graphs under namespaced
ids (``pre/voxel``) → check the wiring. Problems from all steps are collected and raised
together as one :class:`~graphkit.errors.GraphCheckError`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import pydantic

from graphkit.errors import (
    GraphCheckError,
    Location,
    Problem,
    RegistryError,
    did_you_mean,
    did_you_mean_cell,
)
from graphkit.graph import Edge, Graph, Node, check_wiring, param_problems
from graphkit.registry import Registry, default_registry, import_cell
from graphkit.spec import ENDPOINT, GraphSpec, split_arg_decl
from graphkit.yamlsource import SourcedData, YamlProblem, load_yaml, parse_scalar

ARG_REF = re.compile(r"\$\{([^}]*)\}")


class _MissingArg:
    """Value of a declared argument that was not given (already reported)."""


MISSING_ARG: Any = _MissingArg()
RESERVED_SET_KEYS = ("cell",)


@dataclass(frozen=True)
class Override:
    """One ``--set id.key=value`` (``key`` may be dotted into nested params, or ``cell``)."""

    cell_id: str
    key: tuple[str, ...]
    value: Any
    text: str

    @property
    def location(self) -> Location:
        return Location(f"--set {self.text}")

    @classmethod
    def parse(cls, text: str) -> Override:
        target, eq, raw = text.partition("=")
        cell_id, dot, key = target.strip().partition(".")
        if not eq or not dot or not cell_id or not key:
            raise ValueError(f"--set '{text}' must look like cell.param=value "
                             "(or cell.cell=OtherCell)")
        return cls(cell_id, tuple(key.split(".")), parse_scalar(raw), text)


def parse_arg(text: str) -> tuple[str, Any]:
    """Parse ``--arg name=value``."""
    name, eq, raw = text.partition("=")
    if not eq or not name.strip():
        raise ValueError(f"--arg '{text}' must look like name=value")
    return name.strip(), parse_scalar(raw)


@dataclass
class _Exposed:
    inputs: dict[str, list[tuple[str, str]]] = field(default_factory=dict)
    outputs: dict[str, tuple[str, str]] = field(default_factory=dict)


@dataclass
class _Context:
    registry: Registry
    allow_import: bool
    overrides: list[Override]
    used_overrides: set[int] = field(default_factory=set)
    problems: list[Problem] = field(default_factory=list)
    nodes: dict[str, Node] = field(default_factory=dict)
    edges: list[Edge] = field(default_factory=list)
    exposed_hint: dict[tuple[str, str], str] = field(default_factory=dict)
    broken: set[str] = field(default_factory=set)  # ids whose cell failed to load


def is_subgraph(path: str | Path) -> bool:
    """Whether the graph file at ``path`` is a sub-graph: it declares ``inputs:`` for a
    graph that includes it to feed, so it cannot run on its own."""
    import yaml
    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return False
    return isinstance(data, dict) and bool(data.get("inputs"))


def load_graph(path: str | Path, *, args: Mapping[str, Any] | None = None,
               overrides: list[Override] | list[str] | None = None,
               registry: Registry | None = None, allow_import: bool = False,
               text: str | None = None) -> Graph:
    """Load and check a graph file.

    Parameters
    ----------
    path : path of the YAML file (also the name used in messages).
    args : values for graph arguments (``--arg``), overriding their defaults.
    overrides : ``--set`` strings or parsed :class:`Override` objects.
    registry : where cell names are looked up (default: installed entry points).
    allow_import : permit ``cell: module:Class`` references (code outside the registry).
    text : the file's text, if already read.

    Raises
    ------
    GraphCheckError
        With every problem found (``.problems``), each located at file:line:column.
    """
    path = Path(path)
    parsed: list[Override] = []
    problems: list[Problem] = []
    for o in overrides or []:
        if isinstance(o, Override):
            parsed.append(o)
            continue
        try:
            parsed.append(Override.parse(o))
        except ValueError as err:
            problems.append(Problem("bad-override", str(err), Location(f"--set {o}")))
    ctx = _Context(registry or default_registry(), allow_import, parsed, problems=problems)
    spec_info = _load_file(ctx, path, prefix="", passed_args=dict(args or {}),
                           args_location=lambda name: Location(f"--arg {name}"),
                           stack=(), text=text)
    for i, o in enumerate(ctx.overrides):
        if i not in ctx.used_overrides:
            ctx.problems.append(Problem(
                "unknown-cell-id", f"--set names cell '{o.cell_id}', which is not in the "
                f"graph{did_you_mean_cell(o.cell_id, ctx.nodes)}", o.location))
    edges, wiring = check_wiring(ctx.nodes, ctx.edges, ctx.exposed_hint, ctx.broken)
    all_problems = ctx.problems + wiring
    if any(p.severity == "error" for p in all_problems):
        raise GraphCheckError(all_problems)
    name, doc, arg_values = spec_info if spec_info else (path.stem, "", {})
    return Graph(name, dict(ctx.nodes), tuple(edges),
                 tuple(p for p in all_problems if p.severity != "error"),
                 source=str(path), doc=doc, args=arg_values)


def _read(ctx: _Context, path: Path, text: str | None,
          include_loc: Location | None) -> SourcedData | None:
    source = str(path)
    if text is None:
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            where = include_loc or Location(source)
            ctx.problems.append(Problem("file-not-found", f"graph file '{path}' does not "
                                        "exist", where))
            return None
        except (OSError, UnicodeDecodeError) as err:
            ctx.problems.append(Problem("file-unreadable", f"cannot read graph file "
                                        f"'{path}': {err}", include_loc or Location(source)))
            return None
    try:
        sourced = load_yaml(text, source)
    except YamlProblem as err:
        ctx.problems.append(err.problem)
        return None
    if not isinstance(sourced.data, dict):
        ctx.problems.append(Problem("not-a-graph", "a graph file is a mapping with at least "
                                    "'cells:'; got " + type(sourced.data).__name__,
                                    sourced.where(())))
        return None
    return sourced


def _load_file(ctx: _Context, path: Path, prefix: str, passed_args: dict[str, Any],
               args_location: Any, stack: tuple[Path, ...], text: str | None = None,
               include_loc: Location | None = None, exposed: _Exposed | None = None,
               ) -> tuple[str, str, dict[str, Any]] | None:
    resolved = path.resolve()
    if resolved in stack:
        chain = " -> ".join(str(p) for p in stack + (resolved,))
        ctx.problems.append(Problem("include-cycle", f"sub-graphs include each other: "
                                    f"{chain}", include_loc or Location(str(path))))
        return None
    sourced = _read(ctx, path, text, include_loc)
    if sourced is None:
        return None
    try:
        spec = GraphSpec.model_validate(sourced.data)
    except pydantic.ValidationError as err:
        for e in err.errors():
            loc = tuple(e["loc"])  # where() falls back to the nearest located ancestor
            what = ".".join(str(x) for x in loc) or "file"
            text_msg = e["msg"].replace("Value error, ", "")
            if e["type"] == "extra_forbidden" and loc:
                text_msg = (f"unknown key '{loc[-1]}'"
                            f"{did_you_mean(str(loc[-1]), _allowed_keys(loc))}")
            ctx.problems.append(Problem("bad-graph-file", f"{what}: {text_msg}",
                                        sourced.where(loc)))
        return None
    if exposed is None and spec.inputs:  # the file to run, yet it waits to be fed
        including = f"{{graph: {path.name}}}"
        ctx.problems.append(Problem(
            "sub-graph", f"'{path.name}' is a sub-graph: it takes inputs "
            f"({', '.join(spec.inputs)}) from a graph that includes it (a cell entry "
            f"{including}); run that graph instead", sourced.where(("inputs",))))
        return None
    arg_values = _resolve_args(ctx, spec, sourced, passed_args, args_location)
    exposed = exposed if exposed is not None else _Exposed()
    local_nodes: dict[str, str] = {}  # local id -> "cell" or "graph"
    sub_exposed: dict[str, _Exposed] = {}
    for cid, cspec in spec.cells.items():
        full = prefix + cid
        where = sourced.where(("cells", cid))
        if cspec.graph is not None:
            local_nodes[cid] = "graph"
            sub_args = _substitute(ctx, cspec.args, arg_values, sourced, ("cells", cid, "args"))
            sub_args = _apply_overrides(ctx, full, sub_args)
            sub_path = (path.parent / str(_substitute(
                ctx, cspec.graph, arg_values, sourced, ("cells", cid, "graph")))).resolve()
            inner = _Exposed()
            sub_exposed[cid] = inner
            _load_sub(ctx, sub_path, full + "/", sub_args, sourced, cid,
                      stack + (resolved,), where, inner)
            continue
        local_nodes[cid] = "cell"
        _add_cell(ctx, sourced, cid, full, cspec, arg_values, where)

    for i, conn in enumerate(spec.connections):
        _add_connection(ctx, conn, sourced.where(("connections", i)), prefix,
                        local_nodes, sub_exposed)
    _expose(ctx, spec, sourced, prefix, local_nodes, sub_exposed, exposed)
    return spec.graph or path.stem, spec.doc, arg_values


def _add_cell(ctx: _Context, sourced: SourcedData, cid: str, full: str, cspec: Any,
              arg_values: dict[str, Any], where: Location) -> None:
    """Resolve one cell entry: arguments, --set overrides, class lookup, params."""
    before = len(ctx.problems)
    params = _substitute(ctx, cspec.params, arg_values, sourced, ("cells", cid, "params"))
    unresolved = len(ctx.problems) > before or _has_missing(params)
    type_name, params, set_params = _apply_cell_overrides(ctx, full, cspec.cell, params)
    cls = _lookup(ctx, type_name, sourced, cid, full)
    if cls is None:
        ctx.broken.add(full)
        return
    discard = tuple(cspec.discard)
    if type_name != cspec.cell:  # swapped: the file's params for the old cell may not apply
        fields = cls.Params.model_fields
        for name in [k for k in params if k not in fields and k not in set_params]:
            del params[name]
            ctx.problems.append(Problem(
                "param-dropped", f"param '{name}' of cell '{full}' does not apply to "
                f"{type_name} (set by --set {full}.cell={type_name}); dropped",
                sourced.where(("cells", cid, "params", name)), severity="warning"))
    if unresolved:  # already reported; params are checked once the argument is fixed
        ctx.nodes[full] = Node(full, cls, cls.Params.model_construct(), where, cspec.doc,
                               discard)
        return
    _refuse_inapplicable(ctx, sourced, cid, full, cls, params, set_params)
    try:
        model = cls.Params.model_validate(params)
    except pydantic.ValidationError as err:
        def where_param(name: str) -> Location:
            if name in set_params:
                return next(o.location for o in ctx.overrides
                            if o.cell_id == full and o.key[0] == name)
            return sourced.where(("cells", cid, "params", name))
        found = param_problems(full, cls, err, where_param)
        if type_name != cspec.cell:
            found = [replace(p, message=f"{p.message} (cell type set by --set "
                             f"{full}.cell={type_name})") for p in found]
        ctx.problems.extend(found)
        # Keep the node (unvalidated) so its wiring is still checked and reported.
        model = cls.Params.model_construct()
    ctx.nodes[full] = Node(full, cls, model, where, cspec.doc, discard)


def _refuse_inapplicable(ctx: _Context, sourced: SourcedData, cid: str, full: str, cls: Any,
                         params: dict[str, Any], set_params: set[str]) -> None:
    """Params that do not apply with the others (``Params.inapplicable``, as a source's
    other backends' params): the file's are dropped with a warning when ``--set`` chose
    the mode that decides, else each is an error at its own line. Removed from
    ``params`` either way, so validation reports nothing twice."""
    for name, (why, decider) in cls.Params.inapplicable(params).items():
        del params[name]
        if decider in set_params and name not in set_params:
            ctx.problems.append(Problem(
                "param-dropped", f"param '{name}' of cell '{full}' {why} (set by --set "
                f"{full}.{decider}); dropped", sourced.where(("cells", cid, "params", name)),
                severity="warning"))
            continue
        where = (next(o.location for o in ctx.overrides
                      if o.cell_id == full and o.key[0] == name)
                 if name in set_params else sourced.where(("cells", cid, "params", name)))
        ctx.problems.append(Problem("invalid-param", f"param '{name}' of cell '{full}' "
                                    f"({cls.name}) {why}", where))


def _allowed_keys(loc: tuple[Any, ...]) -> list[str]:
    if len(loc) >= 3 and loc[0] == "cells":
        return list(GraphSpec.model_fields["cells"].annotation.__args__[1].model_fields)
    return list(GraphSpec.model_fields)


def _load_sub(ctx: _Context, sub_path: Path, prefix: str, sub_args: dict[str, Any],
              outer: SourcedData, cid: str, stack: tuple[Path, ...], where: Location,
              inner: _Exposed) -> None:
    _load_file(ctx, sub_path, prefix, sub_args,
               lambda name: outer.where(("cells", cid, "args", name)), stack,
               include_loc=where, exposed=inner)
    for name, targets in inner.inputs.items():
        for target in targets:
            ctx.exposed_hint[target] = f"{prefix[:-1]}.{name}"


def _resolve_args(ctx: _Context, spec: GraphSpec, sourced: SourcedData,
                  passed: dict[str, Any], passed_location: Any) -> dict[str, Any]:
    values: dict[str, Any] = {}
    for name, decl in spec.args.items():
        has_default, default, _doc = split_arg_decl(decl)
        if name in passed:
            values[name] = passed[name]
        elif has_default:
            values[name] = default
        else:
            values[name] = MISSING_ARG
            ctx.problems.append(Problem("missing-arg", f"graph argument '{name}' has no "
                                        f"default and was not given (--arg {name}=...)",
                                        sourced.where(("args", name))))
    for name in passed:
        if name not in spec.args:
            ctx.problems.append(Problem("unknown-arg", f"graph '{sourced.source}' has no "
                                        f"argument '{name}'{did_you_mean(name, spec.args)} "
                                        f"(arguments: {', '.join(spec.args) or 'none'})",
                                        passed_location(name)))
    return values


def _substitute(ctx: _Context, value: Any, args: dict[str, Any], sourced: SourcedData,
                path: tuple[Any, ...]) -> Any:
    """Replace ``${name}`` by argument values: a whole-string reference keeps the type."""
    if isinstance(value, dict):
        return {k: _substitute(ctx, v, args, sourced, path + (k,)) for k, v in value.items()}
    if isinstance(value, list):
        return [_substitute(ctx, v, args, sourced, path + (i,)) for i, v in enumerate(value)]
    if not isinstance(value, str) or "${" not in value:
        return value
    whole = ARG_REF.fullmatch(value)
    if whole:
        name = whole.group(1).strip()
        if name in args:
            return args[name]
        _unknown_arg(ctx, name, args, sourced, path)
        return value

    def repl(m: re.Match[str]) -> str:
        name = m.group(1).strip()
        if name in args:
            return m.group(0) if args[name] is MISSING_ARG else str(args[name])
        _unknown_arg(ctx, name, args, sourced, path)
        return m.group(0)
    return ARG_REF.sub(repl, value)


def _has_missing(value: Any) -> bool:
    if isinstance(value, dict):
        return any(_has_missing(v) for v in value.values())
    if isinstance(value, list):
        return any(_has_missing(v) for v in value)
    return value is MISSING_ARG


def _unknown_arg(ctx: _Context, name: str, args: dict[str, Any], sourced: SourcedData,
                 path: tuple[Any, ...]) -> None:
    ctx.problems.append(Problem("unknown-arg", f"'${{{name}}}' refers to no graph argument"
                                f"{did_you_mean(name, args)} (declare it under 'args:')",
                                sourced.where(path)))


def _apply_overrides(ctx: _Context, full: str, values: dict[str, Any]) -> dict[str, Any]:
    out = dict(values)
    for i, o in enumerate(ctx.overrides):
        if o.cell_id == full:
            ctx.used_overrides.add(i)
            _set_nested(out, o.key, o.value)
    return out


def _apply_cell_overrides(ctx: _Context, full: str, type_name: str, params: dict[str, Any]
                          ) -> tuple[str, dict[str, Any], set[str]]:
    out = dict(params)
    touched: set[str] = set()
    for i, o in enumerate(ctx.overrides):
        if o.cell_id != full:
            continue
        ctx.used_overrides.add(i)
        if o.key == ("cell",):
            type_name = str(o.value)
        else:
            _set_nested(out, o.key, o.value)
            touched.add(o.key[0])
    return type_name, out, touched


def _set_nested(target: dict[str, Any], key: tuple[str, ...], value: Any) -> None:
    for part in key[:-1]:
        nxt = target.get(part)
        if not isinstance(nxt, dict):
            nxt = {}
        target[part] = nxt = dict(nxt)
        target = nxt
    target[key[-1]] = value


def _lookup(ctx: _Context, type_name: str, sourced: SourcedData, cid: str, full: str):
    set_loc = next((o.location for o in ctx.overrides
                    if o.cell_id == full and o.key == ("cell",)), None)
    where = set_loc or sourced.where(("cells", cid, "cell"))
    if ":" in type_name:
        if not ctx.allow_import:
            ctx.problems.append(Problem("import-refused", f"cell '{full}' names code "
                                        f"'{type_name}' outside the registry; graph files "
                                        "may only name registered cells unless you pass "
                                        "--allow-import", where))
            return None
        try:
            return import_cell(type_name)
        except RegistryError as err:
            ctx.problems.append(Problem("unknown-cell", f"cell '{full}': {err}", where))
            return None
    try:
        return ctx.registry.get(type_name)
    except RegistryError as err:
        ctx.problems.append(Problem("unknown-cell", f"cell '{full}': {err}", where))
        return None


def _parse_endpoint(text: str) -> tuple[str, str] | None:
    m = ENDPOINT.match(text)
    return (m.group(1), m.group(2)) if m else None


def _endpoints(ctx: _Context, text: str, where: Location, prefix: str,
               local_nodes: dict[str, str], sub_exposed: dict[str, _Exposed], side: str
               ) -> list[tuple[str, str]]:
    ep = _parse_endpoint(text)
    if ep is None:
        ctx.problems.append(Problem("bad-connection", f"'{text.strip()}' is not an endpoint; "
                                    "write cell.port", where))
        return []
    cid, port = ep
    if cid not in local_nodes:
        ctx.problems.append(Problem("unknown-cell-id", f"'{text.strip()}' names cell "
                                    f"'{cid}', which is not in the graph"
                                    f"{did_you_mean(cid, local_nodes)}", where))
        return []
    if local_nodes.get(cid) != "graph":
        return [(prefix + cid, port)]
    inner = sub_exposed[cid]
    table = inner.inputs if side == "dst" else inner.outputs
    if port not in table:
        kind = "input" if side == "dst" else "output"
        ctx.problems.append(Problem("unknown-port", f"sub-graph '{prefix + cid}' exposes no "
                                    f"{kind} '{port}'{did_you_mean(port, table)} (exposed "
                                    f"{kind}s: {', '.join(table) or 'none'})", where))
        return []
    found = table[port]
    return list(found) if side == "dst" else [found]


def _add_connection(ctx: _Context, conn: str, where: Location, prefix: str,
                    local_nodes: dict[str, str], sub_exposed: dict[str, _Exposed]) -> None:
    src_text, arrow, dst_text = conn.partition("->")
    if not arrow or not dst_text.strip():
        ctx.problems.append(Problem("bad-connection", f"'{conn}' is not a connection; write "
                                    "'src.port -> dst.port' or 'src.port -> [a.in, b.in]'",
                                    where))
        return
    dst_text = dst_text.strip()
    if dst_text.startswith("[") and dst_text.endswith("]"):
        dst_list = [d for d in dst_text[1:-1].split(",") if d.strip()]
    else:
        dst_list = [dst_text]
    srcs = _endpoints(ctx, src_text, where, prefix, local_nodes, sub_exposed, "src")
    for d in dst_list:
        for dst in _endpoints(ctx, d, where, prefix, local_nodes, sub_exposed, "dst"):
            for src in srcs:
                ctx.edges.append(Edge(src[0], src[1], dst[0], dst[1], where))


def _expose(ctx: _Context, spec: GraphSpec, sourced: SourcedData, prefix: str,
            local_nodes: dict[str, str], sub_exposed: dict[str, _Exposed],
            exposed: _Exposed) -> None:
    for name, targets in spec.inputs.items():
        where = sourced.where(("inputs", name))
        found: list[tuple[str, str]] = []
        for t in [targets] if isinstance(targets, str) else targets:
            found.extend(_endpoints(ctx, t, where, prefix, local_nodes, sub_exposed, "dst"))
        exposed.inputs[name] = found
    for name, target in spec.outputs.items():
        where = sourced.where(("outputs", name))
        got = _endpoints(ctx, target, where, prefix, local_nodes, sub_exposed, "src")
        if got:
            exposed.outputs[name] = got[0]
