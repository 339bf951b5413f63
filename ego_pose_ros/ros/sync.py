"""Joining streams by time: a buffer of timed poses, interpolated at a query stamp.

No ROS here (numpy and scipy only), so it is tested with plain pytest.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from scipy.spatial.transform import Rotation, Slerp


class PoseBuffer:
    """Keeps the last ``capacity`` (stamp_ns, position, quaternion w x y z) samples."""

    def __init__(self, capacity: int = 300):
        self._items: deque = deque(maxlen=capacity)

    def __len__(self) -> int:
        return len(self._items)

    @property
    def latest_ns(self) -> int | None:
        return self._items[-1][0] if self._items else None

    def add(self, stamp_ns: int, position, quat_wxyz) -> bool:
        """Add a sample; a stamp not after the latest one is refused (returns False)."""
        if self._items and stamp_ns <= self._items[-1][0]:
            return False
        self._items.append((int(stamp_ns), np.asarray(position, float),
                            np.asarray(quat_wxyz, float)))
        return True

    def at(self, stamp_ns: int, max_gap_ns: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The pose at ``stamp_ns``: the sample itself, or linear / spherical interpolation
        between the two samples around it when both lie within ``max_gap_ns``; None if the
        buffer does not cover the stamp."""
        if not self._items:
            return None
        stamps = np.array([s for s, _, _ in self._items])
        k = int(np.searchsorted(stamps, stamp_ns))
        if k < len(stamps) and stamps[k] == stamp_ns:
            _, p, q = self._items[k]
            return p.copy(), q.copy()
        if k == 0 or k == len(stamps):
            return None
        (t0, p0, q0), (t1, p1, q1) = self._items[k - 1], self._items[k]
        if stamp_ns - t0 > max_gap_ns or t1 - stamp_ns > max_gap_ns:
            return None
        w = (stamp_ns - t0) / (t1 - t0)
        rots = Rotation.from_quat(np.stack([q0, q1])[:, [1, 2, 3, 0]])
        q = Slerp([0.0, 1.0], rots)([w]).as_quat()[0]
        return (1 - w) * p0 + w * p1, np.array([q[3], q[0], q[1], q[2]])
