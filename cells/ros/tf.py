"""Camera poses from tf, as tf2 looks them up: every frame pair's recent transforms from
``/tf`` (interpolated at the requested time), those of ``/tf_static`` at any time,
composed along the tree between two named frames."""

from __future__ import annotations

import bisect
import threading
from collections import deque
from typing import Any

import numpy as np

from cells.ros.messages import matrix_of_transform, stamp_of

HISTORY = 200  # transforms kept per dynamic frame pair (a few seconds at 50 Hz)
TOLERANCE_NS = 100_000_000  # how far past its newest transform a pair may be used (0.1 s)


class _Edge:
    """The transforms of one (parent, child) pair, oldest first."""

    def __init__(self, static: bool):
        self.static = static
        self.stamps: deque[int] = deque(maxlen=1 if static else HISTORY)
        self.matrices: deque[np.ndarray] = deque(maxlen=1 if static else HISTORY)

    def add(self, stamp: int, m: np.ndarray) -> None:
        if self.stamps and stamp < self.stamps[-1]:
            self.stamps.clear()  # time went back (a replayed bag): start again
            self.matrices.clear()
        self.stamps.append(stamp)
        self.matrices.append(m)

    def at(self, t: int | None) -> np.ndarray | None:
        if self.static or t is None:
            return self.matrices[-1]
        stamps = list(self.stamps)
        i = bisect.bisect_left(stamps, t)
        if i < len(stamps) and stamps[i] == t:
            return self.matrices[i]
        if i == 0:
            return self.matrices[0] if stamps[0] - t <= TOLERANCE_NS else None
        if i == len(stamps):
            return self.matrices[-1] if t - stamps[-1] <= TOLERANCE_NS else None
        return _interpolate(self.matrices[i - 1], self.matrices[i],
                            (t - stamps[i - 1]) / (stamps[i] - stamps[i - 1]))


def _interpolate(a: np.ndarray, b: np.ndarray, alpha: float) -> np.ndarray:
    """Translation linearly, rotation by slerp, as tf2 interpolates."""
    from scipy.spatial.transform import Rotation, Slerp
    rots = Rotation.from_matrix(np.stack([a[:3, :3], b[:3, :3]]))
    m = np.eye(4)
    m[:3, :3] = Slerp([0.0, 1.0], rots)(alpha).as_matrix()
    m[:3, 3] = (1 - alpha) * a[:3, 3] + alpha * b[:3, 3]
    return m


class TransformTree:
    """Transforms keyed by (parent, child): ``pose(world, camera, t)`` is the 4x4 pose of
    ``camera`` in ``world`` (camera-to-world) at time ``t`` (ns), found by walking the
    tree either way. Thread-safe: the subscription threads add, the source reads."""

    def __init__(self) -> None:
        self._edges: dict[tuple[str, str], _Edge] = {}
        self._lock = threading.Lock()

    def add(self, msg: Any, static: bool = False) -> int:
        """Take a TFMessage's transforms; returns how many. DataError on a bad one (the
        others are kept)."""
        bad = None
        n = 0
        for t in msg.transforms:
            parent = t.header.frame_id.lstrip("/")
            child = t.child_frame_id.lstrip("/")
            try:
                m = matrix_of_transform(t.transform)
            except Exception as err:
                bad = err
                continue
            with self._lock:
                edge = self._edges.get((parent, child))
                if edge is None:
                    edge = self._edges[(parent, child)] = _Edge(static)
                edge.add(stamp_of(t), m)
            n += 1
        if bad is not None:
            raise bad
        return n

    def pose(self, world: str, camera: str, t: int | None = None) -> np.ndarray | None:
        """Camera-to-world 4x4 at ``t`` ns (the newest when None), or None when the tree
        does not join the two frames at that time."""
        world, camera = world.lstrip("/"), camera.lstrip("/")
        if world == camera:
            return np.eye(4)
        links: dict[str, list[tuple[str, np.ndarray]]] = {}
        with self._lock:
            for (parent, child), edge in self._edges.items():
                m = edge.at(t)
                if m is None:
                    continue
                links.setdefault(parent, []).append((child, m))  # child-to-parent
                links.setdefault(child, []).append((parent, np.linalg.inv(m)))
        pose = {world: np.eye(4)}  # frame -> frame-to-world
        queue = deque([world])
        while queue:
            frame = queue.popleft()
            for other, m in links.get(frame, []):
                if other not in pose:
                    pose[other] = pose[frame] @ m
                    if other == camera:
                        return pose[other]
                    queue.append(other)
        return None

    def frames(self) -> set[str]:
        with self._lock:
            return {f for pair in self._edges for f in pair}
