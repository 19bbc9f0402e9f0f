"""Furniture patterns (YAML) and their matching on a part graph with networkx.

A pattern names roles (``top``, ``leg`` …), each with a weight, a count of instances, and
attribute ranges a part must meet; ``touch`` lists which roles must touch (for each
instance of the second role, the first listed partner role present in the match). The part
graph has a vertex per part and an edge between parts closer than ``touch_distance``
(minimum point distance, KD-tree). A match is a subgraph monomorphism from a pattern graph
— some instances of each role — into the part graph (networkx ``GraphMatcher``); partial
matches are tried from the highest score down, so a partly seen object still gets the
share of its pattern's weight that was seen: score = matched weight / total weight; of
equal scores, the match of more parts wins. ``without`` refuses a match beside a part it
cannot have (a stool's seat beside a back).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np
import pydantic
import yaml
from networkx.algorithms.isomorphism import GraphMatcher
from pydantic import ConfigDict, Field
from scipy.spatial import cKDTree

from cells.geometry.kinect_noise import axial_sigma
from cells.office.parts import FurniturePart

DEFAULT_PATTERNS = Path(__file__).with_name("data") / "patterns.yaml"
Range = tuple[float, float]


class RoleSpec(pydantic.BaseModel):
    """One role of a pattern: a kind of part and how many of them."""

    model_config = ConfigDict(extra="forbid")
    weight: float = Field(gt=0, description="Share of the score per matched instance.")
    count: int = Field(1, ge=1, le=8, description="Instances at most.")
    required: bool = Field(False, description="A match must contain this role.")
    where: dict[str, Range | list[str]] = Field(
        default_factory=dict, description="Attribute ranges [min, max] or allowed values.")


class Relation(pydantic.BaseModel):
    """Each part of role ``between[1]`` lies within ``distance`` of a part of role
    ``between[0]``; with ``align: [attr_b, attr_a, tol]`` also |b.attr_b − a.attr_a| ≤
    tol (e.g. a leg's top at the table top's underside)."""

    model_config = ConfigDict(extra="forbid")
    between: tuple[str, str]
    distance: float | None = Field(None, gt=0, description="Metres (default: the cell's "
                                   "touch_distance).")
    align: tuple[str, str, float] | None = None


def _relation(value: Any) -> Any:
    if isinstance(value, (list, tuple)) and len(value) in (2, 3):
        return {"between": value[:2], "distance": value[2] if len(value) == 3 else None}
    return value


class Exclusion(pydantic.BaseModel):
    """A match is refused when a part outside it, within ``distance`` of its ``near``
    part, meets ``where``: what the object does not have (a stool has no back)."""

    model_config = ConfigDict(extra="forbid")
    near: str
    where: dict[str, Range | list[str]]
    distance: float = Field(0.15, gt=0, description="Metres.")


class PatternSpec(pydantic.BaseModel):
    """An object class as parts and which of them touch."""

    model_config = ConfigDict(extra="forbid")
    doc: str = ""
    reports: str | None = Field(None, description="The class a match is reported as "
                                "(default: the pattern's name): several patterns, one "
                                "class — a swivel chair and a four-legged one are chairs.")
    threshold: float = Field(0.5, gt=0, le=1, description="Least score reported.")
    parts: dict[str, RoleSpec]
    anchor: list[str] = Field(default_factory=list, description="A match must contain one "
                              "of these roles (default: any required role, else any).")
    touch: list[Relation] = Field(default_factory=list, description="[a, b], [a, b, "
                                  "distance] or a Relation mapping.")
    without: list[Exclusion] = Field(default_factory=list, description="Parts the "
                                     "object cannot have beside it.")
    joins: list[str] = Field(default_factory=list, description="Patterns whose match "
                             "a match of this one joins when their parts touch: two "
                             "views of one object (an armchair's rear and its front).")

    _touch = pydantic.field_validator("touch", mode="before")(
        classmethod(lambda cls, v: [_relation(t) for t in v] if isinstance(v, list) else v))

    @pydantic.model_validator(mode="after")
    def _roles(self) -> PatternSpec:
        known = set(self.parts)
        for name in [*self.anchor, *(r for rel in self.touch for r in rel.between),
                     *(e.near for e in self.without)]:
            if name not in known:
                raise ValueError(f"unknown role '{name}'; roles: {', '.join(sorted(known))}")
        return self

    @property
    def total_weight(self) -> float:
        return sum(r.weight * r.count for r in self.parts.values())


class PatternFile(pydantic.BaseModel):
    model_config = ConfigDict(extra="forbid")
    patterns: dict[str, PatternSpec]

    @pydantic.model_validator(mode="after")
    def _joins(self) -> PatternFile:
        for name, spec in self.patterns.items():
            for other in spec.joins:
                if other not in self.patterns:
                    raise ValueError(f"pattern '{name}' joins unknown pattern '{other}'; "
                                     f"patterns: {', '.join(self.patterns)}")
        return self


def load_patterns(path: str | Path | None = None) -> dict[str, PatternSpec]:
    """The patterns of a YAML file (default: the shipped table, chairs, stools and
    shelf)."""
    path = Path(path) if path else DEFAULT_PATTERNS
    try:
        data = yaml.safe_load(path.read_text())
        return PatternFile.model_validate(data).patterns
    except OSError as err:
        raise ValueError(f"{path}: cannot read patterns ({err.strerror})") from None
    except yaml.YAMLError as err:
        raise ValueError(f"{path}: not valid YAML ({err})") from None
    except pydantic.ValidationError as err:
        lines = []
        for e in err.errors():  # a check of the whole file has no place (loc) to name
            where = ".".join(str(x) for x in e["loc"])
            lines.append(f"{path}: {where + ': ' if where else ''}"
                         f"{e['msg'].removeprefix('Value error, ')}")
        raise ValueError("\n".join(lines)) from None


METRIC = ("bottom", "top", "height", "length", "width")
"""The attributes a part's ``slack`` widens (metres)."""


def fits(attrs: dict[str, Any], where: dict[str, Any]) -> bool:
    """Whether part attributes meet every condition of a role; a metric condition
    (``METRIC``) is widened by the part's ``slack`` (metres, 0 if absent): what the
    sensor's noise at the part's range makes of its extents."""
    slack = float(attrs.get("slack", 0.0))
    for key, cond in where.items():
        value = attrs.get(key)
        if value is None:
            return False
        if isinstance(value, str):
            if value not in cond:
                return False
        elif key in METRIC:
            if not (cond[0] - slack <= value <= cond[1] + slack):
                return False
        elif not (cond[0] <= value <= cond[1]):
            return False
    return True


def part_graph(parts: list[FurniturePart], touch_distance: float,
               max_points: int = 150, noise_slack: float = 0.0) -> nx.Graph:
    """Vertices: part ids with their attributes (and ``slack``: ``noise_slack`` × the
    Kinect's axial noise at the part's range, metres); edges: parts closer than
    ``touch_distance`` (metres, minimum distance between their points, each part thinned
    to ``max_points`` evenly spread points)."""
    g = nx.Graph()
    for p in parts:
        slack = noise_slack * float(axial_sigma(p.range)) if p.range > 0 else 0.0
        g.add_node(p.id, **p.attributes(), slack=slack)
    if len(parts) < 2:
        return g
    thin = [p.points[:: max(1, len(p.points) // max_points)] for p in parts]
    lo = np.array([t.min(axis=0) for t in thin])
    hi = np.array([t.max(axis=0) for t in thin])
    # Gap between bounding boxes: a lower bound of the distance, for every pair at once.
    gap = np.maximum(0, np.maximum(lo[:, None] - hi[None], lo[None] - hi[:, None]))
    near = np.linalg.norm(gap, axis=2) <= touch_distance
    trees: dict[int, cKDTree] = {}
    for a, b in zip(*np.nonzero(np.triu(near, 1))):
        tree = trees.get(b) or trees.setdefault(b, cKDTree(thin[b]))
        d, _ = tree.query(thin[a], distance_upper_bound=touch_distance)
        if np.isfinite(d).any():
            g.add_edge(parts[a].id, parts[b].id, distance=float(d.min()))
    return g


@dataclass(eq=False)
class Match:
    """Pattern ``pattern`` matched with ``score``, reported as class ``name``;
    ``roles``: part id → role name."""

    name: str
    score: float
    roles: dict[int, str]
    pattern: str = ""


def relation_distance(rel: Relation, default: float) -> float:
    return float(rel.distance) if rel.distance is not None else default


def _pattern_graph(spec: PatternSpec, counts: dict[str, int], default: float) -> nx.Graph:
    p = nx.Graph()
    for role, n in counts.items():
        for i in range(n):
            p.add_node((role, i), role=role)
    for role, n in counts.items():
        partners = [t for t in spec.touch if t.between[1] == role
                    and counts.get(t.between[0], 0)]
        if not partners:
            continue
        rel = partners[0]
        first, limit = rel.between[0], relation_distance(rel, default)
        for i in range(n):
            for j in range(counts[first]):
                p.add_edge((first, j), (role, i), limit=limit, align=rel.align,
                           ends=((first, j), (role, i)))
    return p


def _aligned(graph: nx.Graph, pattern: nx.Graph, mapping: dict[Any, Any]) -> bool:
    """Whether a mapping (part → pattern node) meets the pattern's align conditions."""
    back = {v: k for k, v in mapping.items()}
    for _, _, e in pattern.edges(data=True):
        if e["align"] is None:
            continue
        attr_b, attr_a, tol = e["align"]
        a, b = (graph.nodes[back[n]] for n in e["ends"])
        if abs(b[attr_b] - a[attr_a]) > tol:
            return False
    return True


def _excluded(graph: nx.Graph, spec: PatternSpec, mapping: dict[Any, Any]) -> bool:
    """Whether a part outside the match (part → pattern node) meets one of the
    pattern's exclusions beside the part of its role."""
    for rule in spec.without:
        for part, (role, _) in mapping.items():
            if role != rule.near:
                continue
            for other in graph.neighbors(part):
                if (other not in mapping
                        and graph.edges[part, other]["distance"] <= rule.distance
                        and fits(graph.nodes[other], rule.where)):
                    return True
    return False


def _combinations(spec: PatternSpec) -> list[tuple[float, dict[str, int]]]:
    """Instance counts per role, highest score first (ties: fewer parts first)."""
    roles = list(spec.parts)
    anchors = set(spec.anchor or [r for r, s in spec.parts.items() if s.required] or roles)
    out = []
    for counts in itertools.product(*[range(spec.parts[r].count + 1) for r in roles]):
        chosen = dict(zip(roles, counts))
        if not any(chosen[a] for a in anchors):
            continue
        if any(s.required and not chosen[r] for r, s in spec.parts.items()):
            continue
        score = sum(spec.parts[r].weight * n for r, n in chosen.items()) / spec.total_weight
        if score >= spec.threshold - 1e-9:
            out.append((score, {r: n for r, n in chosen.items() if n}))
    out.sort(key=lambda t: (-t[0], sum(t[1].values())))
    return out


def _edge_ok(g_edge: dict[str, Any], p_edge: dict[str, Any]) -> bool:
    return g_edge["distance"] <= p_edge["limit"]


def best_match(graph: nx.Graph, patterns: dict[str, PatternSpec], touch_distance: float,
               beside: nx.Graph | None = None) -> Match | None:
    """The highest-scoring match of any pattern in ``graph``; of equal scores, the one
    that explains more parts (an armchair's front and two arms, not a table of one of
    its arms), then pattern order."""
    best: Match | None = None
    for name, spec in patterns.items():
        # Which roles each part could play prunes the search before networkx runs.
        able = {r: {n for n, a in graph.nodes(data=True) if fits(a, s.where)}
                for r, s in spec.parts.items()}
        for score, counts in _combinations(spec):
            if best is not None and score < best.score - 1e-9:
                break
            if best is not None and (score <= best.score + 1e-9
                                     and sum(counts.values()) <= len(best.roles)):
                continue
            if any(len(able[r]) < n for r, n in counts.items()):
                continue
            pattern = _pattern_graph(spec, counts, touch_distance)
            matcher = GraphMatcher(graph, pattern, node_match=lambda g, p, _s=spec: fits(
                g, _s.parts[p["role"]].where), edge_match=_edge_ok)
            found = next((m for m in matcher.subgraph_monomorphisms_iter()
                          if _aligned(graph, pattern, m)
                          and not _excluded(graph if beside is None else beside, spec,
                                            m)), None)
            if found is not None:
                best = Match(spec.reports or name, score,
                             {part: role[0] for part, role in found.items()}, name)
                break
    return best


def match_all(parts: list[FurniturePart], patterns: dict[str, PatternSpec],
              touch_distance: float, noise_slack: float = 0.0) -> list[Match]:
    """Objects in a part set: per connected group of touching parts, the best match, its
    parts removed, again, until nothing matches. A match's exclusions see every part
    beside it, those of objects matched before it too (a desk's top beside the drawer
    cabinet an armchair pattern would take). ``noise_slack``: see ``part_graph``."""
    reach = max([touch_distance] + [relation_distance(t, touch_distance)
                                     for s in patterns.values() for t in s.touch])
    graph = part_graph(parts, reach, noise_slack=noise_slack)
    out = []
    for component in nx.connected_components(graph):
        sub = graph.subgraph(component).copy()
        while sub.number_of_nodes():
            m = best_match(sub, patterns, touch_distance, graph)
            if m is None:
                break
            out.append(m)
            sub.remove_nodes_from(m.roles)
    return out
