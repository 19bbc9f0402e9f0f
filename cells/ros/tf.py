"""Camera poses from tf: the newest transform of each frame pair from ``/tf``, every one
from ``/tf_static``, composed along the tree between two named frames."""

from __future__ import annotations

import threading
from collections import deque
from typing import Any

import numpy as np

from cells.ros.messages import matrix_of_transform


class TransformTree:
    """Transforms keyed by (parent, child): ``pose(world, camera)`` is the 4x4 pose of
    ``camera`` in ``world`` (camera-to-world), found by walking the tree either way.
    Thread-safe: the subscription thread adds, the source reads."""

    def __init__(self) -> None:
        self._edges: dict[tuple[str, str], np.ndarray] = {}
        self._lock = threading.Lock()

    def add(self, msg: Any) -> int:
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
                self._edges[(parent, child)] = m
            n += 1
        if bad is not None:
            raise bad
        return n

    def pose(self, world: str, camera: str) -> np.ndarray | None:
        """Camera-to-world 4x4, or None when the tree does not join the two frames."""
        world, camera = world.lstrip("/"), camera.lstrip("/")
        if world == camera:
            return np.eye(4)
        with self._lock:
            edges = dict(self._edges)
        links: dict[str, list[tuple[str, np.ndarray]]] = {}
        for (parent, child), m in edges.items():
            links.setdefault(parent, []).append((child, m))  # child-to-parent m
            links.setdefault(child, []).append((parent, np.linalg.inv(m)))
        # breadth-first from the world: pose[f] maps frame f to the world
        pose = {world: np.eye(4)}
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
