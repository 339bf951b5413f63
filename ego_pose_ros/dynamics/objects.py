"""Where each estimated object is simulated, frame by frame: one rule for the physics node,
scoring and fine-tuning (dynamics/loop.py).

- A movable object (the box) enters the simulation where the estimator first puts it; from
  then on the simulation moves it (the humanoid pushes it) and later estimates are not used.
- A fixed object (chair, obstacle) follows its estimate (the object tracker's nearest
  sighting so far, which grows more accurate as the camera comes nearer; scene/markers.py)
  until the kinematic root first
  comes within REACH_M of it, horizontally; from then on it stays where it is, so that
  nothing moves under a body that may touch it. Placed where first seen, the chairs stood
  where they were 1.5-1.8 m away, and the simulated pelvis missed the seat in half of the
  sit takes.

Only what a frame has seen is used: an online rule, the same in the node and offline.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ego_pose_ros.scene.objects import SceneObject

REACH_M = 1.0


class ObjectPlacer:
    """The objects to simulate, as the estimates of a stream come (:meth:`observe`) and the
    kinematic root moves (:meth:`objects`)."""

    def __init__(self, described: list[SceneObject]):
        self.described = list(described)
        self._pose: dict[str, tuple[np.ndarray, float]] = {}
        self.settled: set[str] = set()  # fixed objects that no longer follow their estimate

    def wants(self, name: str) -> bool:
        """Whether a new estimate of ``name`` would still be used."""
        obj = next((o for o in self.described if o.name == name), None)
        if obj is None or name in self.settled:
            return False
        return not (obj.movable and name in self._pose)

    def observe(self, name: str, position, yaw: float) -> None:
        """An estimate of object ``name`` (position (3,), yaw rad), kept if still wanted."""
        if self.wants(name):
            self._pose[name] = (np.array(position, float), float(yaw))

    def objects(self, root_xy) -> list[SceneObject]:
        """The objects seen so far, where they are simulated at a frame whose kinematic root
        is at ``root_xy``; a fixed object within REACH_M of it settles where it is."""
        root_xy = np.asarray(root_xy, float)[:2]
        out = []
        for obj in self.described:
            if obj.name not in self._pose:
                continue
            p, yaw = self._pose[obj.name]
            if not obj.movable and np.linalg.norm(p[:2] - root_xy) < REACH_M:
                self.settled.add(obj.name)
            out.append(dataclasses.replace(obj, position=p.copy(), yaw=yaw))
        return out


def placement_tracks(described: list[SceneObject], estimates: dict[str, np.ndarray],
                     root_xy: np.ndarray) -> dict[str, np.ndarray]:
    """Per object: (T, 4) the position and yaw it is simulated at in each frame of a take
    (NaN before it is seen), by :class:`ObjectPlacer` over the take's ``estimates`` (each
    (T, 4), NaN until first seen) and kinematic root positions ``root_xy`` (T, >= 2)."""
    placer = ObjectPlacer(described)
    T = len(root_xy)
    out = {o.name: np.full((T, 4), np.nan) for o in described if o.name in estimates}
    for t in range(T):
        for name, track in estimates.items():
            if name in out and np.isfinite(track[t, 0]):
                placer.observe(name, track[t, :3], track[t, 3])
        for obj in placer.objects(root_xy[t]):
            out[obj.name][t] = np.r_[obj.position, obj.yaw]
    return out
