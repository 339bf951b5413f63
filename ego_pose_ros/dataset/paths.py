"""Where a take's walk goes in the room: its start (uniform in a START_RADIUS_M circle, as in
the seed), a gentle random yaw-rate schedule, and a pull towards the centre near a wall
(dataset/takes.py; walks.integrate turns the walk by these rates about the planted foot)."""

from __future__ import annotations

import numpy as np

from ego_pose_ros.dataset import poses
from ego_pose_ros.scene.assemble import ROOM_HALF_M

START_RADIUS_M = 3.0  # the start is drawn uniformly in a circle of this radius (the seed's)
WALL_MARGIN_M = 1.5  # steer away from a wall closer than this
STRAIGHT_P = 0.5  # a schedule's segment adds no yaw this often: the walk goes as captured


def yaw_schedule(rng, T: int, max_rate: float) -> np.ndarray:
    """A smooth random yaw rate (rad/s): segments of 1-2 s blended with smoothsteps, each
    straight (no added yaw) with probability STRAIGHT_P, else turning at a rate drawn
    uniformly within ``max_rate``."""
    rate = np.zeros(T)
    t, current = 0, 0.0
    while t < T:
        length = int(rng.integers(30, 61))
        target = float(rng.uniform(-max_rate, max_rate))
        if rng.uniform() < STRAIGHT_P:
            target = 0.0
        ramp = poses.smoothstep(np.arange(length) / 15.0)
        rate[t:t + length] = (current + (target - current) * ramp)[:T - t]
        current, t = target, t + length
    return rate


def steer(schedule: np.ndarray, steerable: np.ndarray | None = None):
    """Yaw-rate controller: the schedule, plus a turn towards the centre near a wall (in the
    frames ``steerable`` allows, default all)."""
    def rate(t, xy, yaw):
        t = min(t, len(schedule) - 1)
        extra = schedule[t]
        ahead = xy + 1.0 * np.array([np.cos(yaw), np.sin(yaw)])
        free = steerable is None or steerable[t]
        if free and np.abs(ahead).max() > ROOM_HALF_M - WALL_MARGIN_M:
            to_centre = np.arctan2(-xy[1], -xy[0])
            err = np.angle(np.exp(1j * (to_centre - yaw)))
            extra += float(np.clip(2.0 * err, -1.2, 1.2))
        return extra
    return rate


def draw_start(rng) -> tuple[np.ndarray, float]:
    r = START_RADIUS_M * np.sqrt(rng.uniform())
    a = rng.uniform(0, 2 * np.pi)
    return np.array([r * np.cos(a), r * np.sin(a)]), float(rng.uniform(-np.pi, np.pi))


def in_room(xy: np.ndarray, margin: float = 0.5) -> bool:
    return bool(np.abs(xy).max() < ROOM_HALF_M - margin)
