"""Safe YAML loading that remembers where every value came from.

Graph files are parsed with PyYAML's safe composer and turned into plain Python data by
hand, so that (1) each value's file, line and column is kept for error messages, (2) tags
that would build objects (``!!python/object``) and duplicate keys are errors, not silent
surprises, and (3) alias bombs are bounded.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import yaml

from graphkit.errors import Location, Problem

MAX_NODES = 200_000
MAX_DEPTH = 64

Path = tuple[Any, ...]


class YamlProblem(Exception):
    """Raised internally; carries one located problem."""

    def __init__(self, problem: Problem):
        super().__init__(str(problem))
        self.problem = problem


@dataclass
class SourcedData:
    """Plain data loaded from YAML with the location of each value, keyed by its path.

    ``locations[("cells", "voxel", "params", "leaf")]`` is where that key was written.
    """

    data: Any
    source: str
    locations: dict[Path, Location] = field(default_factory=dict)

    def where(self, path: Path) -> Location:
        """The location of ``path`` or of its nearest ancestor that has one."""
        path = tuple(path)
        while path:
            loc = self.locations.get(path)
            if loc is not None:
                return loc
            path = path[:-1]
        return self.locations.get((), Location(self.source, 1, 1))


def _short(tag: str) -> str:
    return tag.replace("tag:yaml.org,2002:", "!!")


def _loc(source: str, node: yaml.Node) -> Location:
    mark = node.start_mark
    return Location(source, mark.line + 1, mark.column + 1)


class _Builder:
    def __init__(self, source: str):
        self.source = source
        self.locations: dict[Path, Location] = {}
        self.count = 0
        self.constructor = yaml.SafeLoader("")  # used only to build scalars safely

    def fail(self, kind: str, message: str, node: yaml.Node) -> None:
        raise YamlProblem(Problem(kind, message, _loc(self.source, node)))

    def build(self, node: yaml.Node, path: Path, depth: int = 0) -> Any:
        self.count += 1
        if self.count > MAX_NODES:
            self.fail("yaml-too-large", f"document expands to more than {MAX_NODES} values "
                      "(alias bomb?)", node)
        if depth > MAX_DEPTH:
            self.fail("yaml-too-deep", f"document nests deeper than {MAX_DEPTH} levels", node)
        if isinstance(node, yaml.ScalarNode):
            return self.scalar(node)
        if isinstance(node, yaml.SequenceNode):
            self.check_tag(node, "tag:yaml.org,2002:seq")
            out = []
            for i, item in enumerate(node.value):
                self.locations[path + (i,)] = _loc(self.source, item)
                out.append(self.build(item, path + (i,), depth + 1))
            return out
        if isinstance(node, yaml.MappingNode):
            self.check_tag(node, "tag:yaml.org,2002:map")
            out: dict[Any, Any] = {}
            for key_node, value_node in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    self.fail("yaml-merge", "merge keys ('<<') are not supported in graph "
                              "files; write the keys out", key_node)
                if not isinstance(key_node, yaml.ScalarNode):
                    self.fail("yaml-key", "mapping keys must be plain scalars", key_node)
                key = self.scalar(key_node)
                if key in out:
                    self.fail("duplicate-key", f"duplicate key '{key}' (the first one is at "
                              f"{self.locations[path + (key,)]})", key_node)
                self.locations[path + (key,)] = _loc(self.source, key_node)
                out[key] = self.build(value_node, path + (key,), depth + 1)
            return out
        self.fail("yaml-node", f"unexpected YAML node {type(node).__name__}", node)

    def check_tag(self, node: yaml.Node, expected: str) -> None:
        if node.tag != expected:
            self.fail("yaml-tag", f"tag '{_short(node.tag)}' is not allowed in graph files "
                      "(they hold data, never objects or code)", node)

    def scalar(self, node: yaml.ScalarNode) -> Any:
        tag = node.tag
        if not tag.startswith("tag:yaml.org,2002:") or tag.startswith(
                "tag:yaml.org,2002:python"):
            self.fail("yaml-tag", f"tag '{_short(tag)}' is not allowed in graph files "
                      "(they hold data, never objects or code)", node)
        try:
            return self.constructor.construct_object(node, deep=True)
        except yaml.YAMLError as err:
            self.fail("yaml-value", f"bad value: {err}", node)


def load_yaml(text: str, source: str) -> SourcedData:
    """Parse ``text`` (named ``source`` in messages) into :class:`SourcedData`.

    Raises
    ------
    YamlProblem
        On a syntax error (with the parser's line and column), a forbidden tag, a duplicate
        key, or a document that is too large or deep.
    """
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        loc = (Location(source, mark.line + 1, mark.column + 1) if mark
               else Location(source))
        what = " ".join(x for x in (err.context, err.problem) if x)
        raise YamlProblem(Problem("yaml-syntax", f"YAML syntax error: {what}", loc)) from err
    except yaml.YAMLError as err:
        raise YamlProblem(Problem("yaml-syntax", f"YAML error: {err}",
                                  Location(source))) from err
    except RecursionError as err:
        raise YamlProblem(Problem("yaml-too-deep", "document nests too deeply",
                                  Location(source))) from err
    if node is None:
        return SourcedData(None, source, {(): Location(source, 1, 1)})
    builder = _Builder(source)
    builder.locations[()] = _loc(source, node)
    data = builder.build(node, ())
    return SourcedData(data, source, builder.locations)


def parse_scalar(text: str) -> Any:
    """Parse a command-line value the way YAML would (``0.5`` → float, ``[1, 2]`` → list)."""
    try:
        sourced = load_yaml(text, "<command line>")
    except YamlProblem:
        return text
    return text if sourced.data is None and text.strip() not in ("null", "~") else sourced.data
