"""Taps and replay: record what flows along an edge, and feed it back later.

``graphkit run FILE --tap cell.port [--tap-every N]`` writes the port's value every N-th
frame into ``<out>/taps/<cell.port>/frame_NNNNNN<suffix>`` in a format that fits its type
— a value whose class has ``tap_suffix``, ``save_tap(path)`` and ``load_tap(path)``, or
whose class path (``module.Class``) names a codec in the ``graphkit.taps`` entry-point group
(an object with ``suffix``, ``save(path, value)`` and ``load(path)``, so a data type need
not import its file format: point clouds: PCD; meshes: PLY; RGB-D frames and ground
truth: NPZ), numpy arrays as
``.npy``, plain data as JSON, and dataclasses of the cell library (planes, object
descriptions, detections; also in lists and dicts) as NPZ holding their arrays and a
JSON tree of the rest — plus a ``manifest.json`` saying what was recorded.

``graphkit run FILE --replay cell.port=DIR`` rebuilds the graph without the part
upstream of the replayed edges: a :class:`TapReplay` source feeds the recorded values to
the cells downstream, so only those rerun (a slow source or front end is skipped while
tuning the back end).
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import json
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import Field

from graphkit.atomic import atomic_write_text
from graphkit.cell import Cell, EndOfStream, Params, Seekable
from graphkit.errors import GraphCheckError, GraphkitError, Location, Problem, did_you_mean
from graphkit.graph import Edge, Graph, Node, check_wiring
from graphkit.jsonable import to_jsonable
from graphkit.ports import Output

MANIFEST = "manifest.json"
TRUSTED_MODULES = ("cells.", "graphkit.")  # whose types a manifest may name for loading


def tap_ports(graph: Graph, taps: list[str]) -> list[tuple[str, str]]:
    """Check ``cell.port`` names against the graph's outputs."""
    outputs = [f"{nid}.{p.name}" for nid in graph.order for p in graph.nodes[nid].cls.outputs]
    found = []
    for tap in taps:
        if tap not in outputs:
            raise GraphkitError(f"--tap {tap}: the graph has no output '{tap}'"
                                f"{did_you_mean(tap, outputs)}")
        cell, port = tap.split(".", 1)
        found.append((cell, port))
    return found


CODEC_GROUP = "graphkit.taps"


@functools.cache
def registered_codec(cls: type) -> Any | None:
    """The codec registered for ``cls`` under the ``graphkit.taps`` entry-point group (by
    its path ``module.Class``), or None."""
    from importlib.metadata import entry_points
    for ep in entry_points(group=CODEC_GROUP, name=f"{cls.__module__}.{cls.__qualname__}"):
        return ep.load()
    return None


def _writer_for(value: Any) -> tuple[str, str, Any]:
    """(type name, suffix, write(path, value)) for a value."""
    cls = type(value)
    kind = f"{cls.__module__}:{cls.__qualname__}"
    if hasattr(cls, "tap_suffix") and hasattr(value, "save_tap"):
        return kind, cls.tap_suffix, lambda path, v: v.save_tap(path)
    codec = registered_codec(cls)
    if codec is not None:
        return kind, codec.suffix, codec.save
    if isinstance(value, np.ndarray):
        return "numpy.ndarray", ".npy", lambda path, v: np.save(path, v, allow_pickle=False)
    try:
        to_jsonable(value, "tapped value")
        return "json", ".json", lambda path, v: atomic_write_text(
            path, json.dumps(to_jsonable(v)))
    except TypeError:
        pass
    _encode(value, {}, "value")  # raises TypeError naming what cannot be written
    return "tree", ".npz", _write_tree


# -- the "tree" format: dataclasses, lists and dicts of arrays and plain data, as NPZ ----------

def _encode(value: Any, arrays: dict[str, np.ndarray], where: str) -> Any:
    """A JSON tree of ``value`` whose arrays are stored in ``arrays`` by key."""
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        key = f"a{len(arrays)}"
        arrays[key] = value
        return {"__array__": key}
    if isinstance(value, list | tuple):
        return [_encode(v, arrays, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            raise TypeError(f"{where}: dict keys must be strings to be recorded")
        return {"__dict__": {k: _encode(v, arrays, f"{where}.{k}") for k, v in value.items()}}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        cls = type(value)
        name = f"{cls.__module__}:{cls.__qualname__}"
        if not cls.__module__.startswith(TRUSTED_MODULES):
            raise TypeError(f"{where}: {name} is not a graphkit or cells type")
        return {"__dataclass__": name, "fields": {
            f.name: _encode(getattr(value, f.name), arrays, f"{where}.{f.name}")
            for f in dataclasses.fields(value) if f.init}}
    raise TypeError(f"{where}: cannot record a {type(value).__name__}")


def _decode(tree: Any, arrays: Any, where: str) -> Any:
    if isinstance(tree, list):
        return [_decode(v, arrays, where) for v in tree]
    if not isinstance(tree, dict):
        return tree
    if "__array__" in tree:
        return arrays[tree["__array__"]]
    if "__dict__" in tree:
        return {k: _decode(v, arrays, where) for k, v in tree["__dict__"].items()}
    cls = _trusted_type(tree["__dataclass__"], where)
    return cls(**{k: _decode(v, arrays, where) for k, v in tree["fields"].items()})


def _write_tree(path: Path, value: Any) -> None:
    from graphkit.atomic import atomic_open
    arrays: dict[str, np.ndarray] = {}
    tree = _encode(value, arrays, "value")
    with atomic_open(path, "wb") as handle:
        np.savez_compressed(handle, __tree__=np.array(json.dumps(tree)), **arrays)


def _read_tree(path: Path) -> Any:
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k != "__tree__"}
        return _decode(json.loads(str(z["__tree__"])), arrays, str(path))


def _trusted_type(name: str, where: str) -> Any:
    module, _, qualname = name.partition(":")
    if not module.startswith(TRUSTED_MODULES):
        raise GraphkitError(f"{where}: type '{name}' is not one graphkit loads from a tap "
                            f"(types from {', '.join(TRUSTED_MODULES)} only)")
    obj: Any = importlib.import_module(module)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    return obj


class PortObserver:
    """An observer for the sequential and threaded schedulers: wraps the plan steps that
    produce the chosen ``cell.port`` outputs and calls ``record(name, frame, value)`` for
    each value they return on a frame ``wants`` (taps, viewers)."""

    def __init__(self, graph: Graph, taps: list[str]):
        self.ports = tap_ports(graph, taps)

    def wants(self, frame: int) -> bool:
        return True

    def record(self, name: str, frame: int, value: Any) -> None:
        raise NotImplementedError  # subclasses say what recording a value means

    def wrap(self, step: Any) -> None:
        ports = [p for c, p in self.ports if c == step.node_id]
        if not ports:
            return
        process, cell = step.process, step.cell

        def observed(**kwargs: Any) -> Any:
            out = process(**kwargs)
            frame = cell.context.frame if cell.context is not None else -1
            if out and self.wants(frame):
                for port in ports:
                    if port in out:
                        self.record(f"{step.node_id}.{port}", frame, out[port])
            return out

        step.process = observed


class TapRecorder(PortObserver):
    """Writes the chosen outputs every ``every``-th frame into ``folder/<cell.port>/``."""

    def __init__(self, graph: Graph, taps: list[str], folder: Path, every: int = 1):
        if every < 1:
            raise GraphkitError(f"--tap-every must be >= 1; got {every}")
        super().__init__(graph, taps)
        self.folder, self.every = Path(folder), every
        self.manifests: dict[str, dict[str, Any]] = {}
        self._lock = threading.Lock()  # the threaded scheduler records from many threads

    def wants(self, frame: int) -> bool:
        return frame % self.every == 0

    def record(self, name: str, frame: int, value: Any) -> None:
        try:
            type_name, suffix, write = _writer_for(value)
        except TypeError as err:
            raise GraphkitError(f"cannot tap '{name}': {err} (taps write point clouds, "
                                "meshes, arrays, plain data and the cell library's "
                                "dataclasses)") from err
        with self._lock:
            entry = self.manifests.setdefault(name, {"port": name, "type": type_name,
                                                     "suffix": suffix, "every": self.every,
                                                     "frames": []})
            if entry["type"] != type_name:
                raise GraphkitError(f"cannot tap '{name}': it carried {entry['type']} and "
                                    f"now {type_name}; a tap holds one type")
            folder = self.folder / name
            folder.mkdir(parents=True, exist_ok=True)
        write(folder / f"frame_{frame:06d}{suffix}", value)
        with self._lock:
            entry["frames"].append(frame)
            entry["frames"].sort()  # threads may finish frames out of order
            self._write_manifests()

    def write_manifests(self) -> None:
        with self._lock:
            self._write_manifests()

    def _write_manifests(self) -> None:
        for name, entry in self.manifests.items():
            atomic_write_text(self.folder / name / MANIFEST, json.dumps(entry, indent=1))


def read_manifest(folder: str | Path) -> dict[str, Any]:
    path = Path(folder) / MANIFEST
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise GraphkitError(f"{folder}: no {MANIFEST}; is this a tap folder "
                            "(<run>/taps/<cell.port>)?") from None
    except json.JSONDecodeError as err:
        raise GraphkitError(f"{path}: not valid JSON ({err})") from None
    for key in ("port", "type", "suffix", "frames"):
        if key not in manifest:
            raise GraphkitError(f"{path}: no '{key}' entry")
    return manifest


def _loader(manifest: dict[str, Any], where: str) -> Any:
    kind = manifest["type"]
    if kind == "numpy.ndarray":
        return lambda path: np.load(path, allow_pickle=False)
    if kind == "json":
        return lambda path: json.loads(Path(path).read_text())
    if kind == "tree":
        return _read_tree
    cls = _trusted_type(kind, where)
    if hasattr(cls, "load_tap"):
        return cls.load_tap
    codec = registered_codec(cls)
    if codec is None:
        raise GraphkitError(f"{where}: type '{kind}' cannot be loaded from a tap")
    return codec.load


class TapReplay(Cell, Seekable):
    """Feed the values recorded by a tap (``--tap``), frame after frame, then end."""

    outputs = (Output("value", Any, "the recorded value of each recorded frame"),)

    class Params(Params):
        path: str = Field(description="The tap folder: <run>/taps/<cell.port>.")

    def start(self) -> None:
        self._manifest = read_manifest(self.params.path)
        self._load = _loader(self._manifest, str(Path(self.params.path) / MANIFEST))
        self._next = 0

    def frame_count(self) -> int:
        return len(self._manifest["frames"])

    def seek(self, index: int) -> None:
        self._next = index

    def process(self) -> dict[str, Any]:
        frames = self._manifest["frames"]
        if self._next >= len(frames):
            raise EndOfStream
        frame = frames[self._next]
        self._next += 1
        path = Path(self.params.path) / f"frame_{frame:06d}{self._manifest['suffix']}"
        return {"value": self._load(path)}


def replay_graph(graph: Graph, replays: Mapping[str, str | Path]) -> Graph:
    """``graph`` with each replayed ``cell.port`` fed by a :class:`TapReplay` of its
    folder, keeping only the cells that still have work: walking back from the graph's
    ends (sinks, discarded outputs), a replayed edge is where the walk stops. A source
    reached anyway is an error: the replayed edges do not cut it off."""
    outputs = {f"{nid}.{p.name}" for nid in graph.order for p in graph.nodes[nid].cls.outputs}
    frames_seen: dict[str, list[int]] = {}
    for name, folder in replays.items():
        if name not in outputs:
            raise GraphkitError(f"--replay {name}: the graph has no output '{name}'"
                                f"{did_you_mean(name, sorted(outputs))}")
        frames_seen[name] = read_manifest(folder)["frames"]
    lengths = {tuple(f) for f in frames_seen.values()}
    if len(lengths) > 1:
        raise GraphkitError("the replayed taps hold different frames "
                            f"({', '.join(f'{n}: {len(f)}' for n, f in frames_seen.items())});"
                            " record them in one run with the same --tap-every")
    replay_id = {name: "replay_" + name.replace("/", "__").replace(".", "_")
                 for name in replays}
    # what must rerun: walk back from the graph's ends, stopping at replayed edges
    ends = [nid for nid in graph.order if not graph.outgoing(nid)]
    keep: set[str] = set()
    todo = list(ends)
    while todo:
        nid = todo.pop()
        if nid in keep:
            continue
        keep.add(nid)
        todo += [e.src for e in graph.incoming(nid) if f"{e.src}.{e.src_port}" not in replays]
    problems = [Problem("replay-needs-input",
                        f"cell '{nid}' would still run and feed the rerun part (through "
                        f"{', '.join(sorted({f'{e.src}.{e.src_port}' for e in graph.outgoing(nid)}))})"
                        f": replay the edges that leave the part you want to skip too",
                        graph.nodes[nid].location)
                for nid in graph.order if nid in keep and not graph.nodes[nid].cls.inputs]
    if problems:
        raise GraphCheckError(problems)
    nodes: dict[str, Node] = {}
    for name, folder in replays.items():
        nodes[replay_id[name]] = Node(replay_id[name], TapReplay,
                                      TapReplay.Params(path=str(folder)),
                                      Location(f"--replay {name}"))
    edges = []
    for nid in graph.order:
        if nid not in keep:
            continue
        nodes[nid] = graph.nodes[nid]
        for e in graph.incoming(nid):
            name = f"{e.src}.{e.src_port}"
            edges.append(Edge(replay_id[name], "value", e.dst, e.dst_port, e.location)
                         if name in replays else e)
    good, wiring = check_wiring(nodes, edges)
    errors = [p for p in wiring if p.severity == "error"]
    if errors:
        raise GraphCheckError(errors)
    return Graph(f"{graph.name}-replay", nodes, tuple(good), (), graph.source, graph.doc,
                 graph.args)
