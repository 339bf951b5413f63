"""Real walks that can be steered: chaining clips, time warping and heading changes.

A retargeted clip is turned into heading-relative features: per frame, the root's
displacement in its own heading frame, the heading change, the root height, the root
orientation relative to its heading and the joint angles. Features can be chained across
clips of one subject (a motion-graph transition at the best-matching pair of frames,
blended over a few frames), re-timed (a time scale per output frame) and re-integrated from
any start pose with an added yaw rate, which bends a straight walk into a curved path while
keeping the captured legs. Everything but the added yaw and time scale is real motion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.motion.motion import Motion

BLEND_FRAMES = 8
# Clips with these defects are not used to build takes: they are not clean walks.
EXCLUDED_DEFECTS = ("root_backtracking", "uneven_floor")


def heading(quat_wxyz: np.ndarray) -> np.ndarray:
    """Yaw (rad) of the root's forward (x) axis projected on the floor."""
    R = Rotation.from_quat(np.asarray(quat_wxyz)[..., [1, 2, 3, 0]])
    fwd = R.apply(np.array([1.0, 0.0, 0.0]))
    return np.arctan2(fwd[..., 1], fwd[..., 0])


def _rot_z(yaw) -> Rotation:
    yaw = np.asarray(yaw, float)
    return Rotation.from_euler("z", yaw[..., None] if yaw.ndim else yaw)


@dataclass
class WalkFeatures:
    """Heading-relative features of a walk, one row per frame (at ``fps``)."""

    step: np.ndarray  # (T, 2) displacement to the next frame, in the heading frame (m)
    turn: np.ndarray  # (T,) heading change to the next frame (rad)
    height: np.ndarray  # (T,) root height (m)
    tilt: Rotation  # (T,) root orientation relative to its heading
    angles: np.ndarray  # (T, J) joint angles (rad)
    fps: float
    source: list[str]  # the clips used

    @property
    def num_frames(self) -> int:
        return len(self.turn)

    @classmethod
    def from_motion(cls, motion: Motion, layout: JointLayout) -> "WalkFeatures":
        pos = layout.root_pos(motion.qpos)
        quat = layout.root_quat(motion.qpos)
        yaw = np.unwrap(heading(quat))
        delta = np.diff(pos[:, :2], axis=0)
        step = _rot_z(-yaw[:-1]).apply(np.c_[delta, np.zeros(len(delta))])[:, :2]
        step = np.vstack([step, step[-1:]])
        turn = np.append(np.diff(yaw), 0.0)
        tilt = _rot_z(-yaw) * Rotation.from_quat(quat[:, [1, 2, 3, 0]])
        return cls(step, turn, pos[:, 2].copy(), tilt, layout.joint_angles(motion.qpos).copy(),
                   motion.fps, [motion.name])

    def slice(self, start: int, stop: int) -> "WalkFeatures":
        return WalkFeatures(self.step[start:stop], self.turn[start:stop],
                            self.height[start:stop], self.tilt[start:stop],
                            self.angles[start:stop], self.fps, list(self.source))

    def mean_speed(self) -> float:
        return float(np.linalg.norm(self.step, axis=1).mean() * self.fps)


def _match_cost(a: WalkFeatures, i: int, b: WalkFeatures, j: np.ndarray) -> np.ndarray:
    """Pose distance between frame i of a and frames j of b (angles and their velocities)."""
    va = a.angles[min(i + 1, a.num_frames - 1)] - a.angles[i]
    jn = np.minimum(j + 1, b.num_frames - 1)
    vb = b.angles[jn] - b.angles[j]
    return (np.sum((b.angles[j] - a.angles[i]) ** 2, axis=1)
            + 10.0 * np.sum((vb - va) ** 2, axis=1))


def chain(clips: list[WalkFeatures], min_frames: int, rng: np.random.Generator) -> WalkFeatures:
    """Concatenate randomly drawn clips until ``min_frames`` long. Each transition leaves the
    current clip in its last third at the frame pair (i, j) that best matches the next
    clip's first half, and blends over BLEND_FRAMES frames."""
    if not clips:
        raise ValueError("chain: expected at least one clip, found none")
    current = clips[int(rng.integers(len(clips)))]
    out = current
    while out.num_frames < min_frames:
        nxt = clips[int(rng.integers(len(clips)))]
        lo = max(out.num_frames - current.num_frames // 3, out.num_frames - 40)
        lo = max(lo, 0)
        hi = out.num_frames - BLEND_FRAMES - 1
        cand_j = np.arange(0, max(1, nxt.num_frames // 2))
        best = (np.inf, hi, 0)
        for i in range(lo, max(lo + 1, hi)):
            cost = _match_cost(out, i, nxt, cand_j)
            k = int(np.argmin(cost))
            if cost[k] < best[0]:
                best = (float(cost[k]), i, int(cand_j[k]))
        _, i, j = best
        out = _blend(out, i, nxt, j)
        current = nxt
    return out


def _blend(a: WalkFeatures, i: int, b: WalkFeatures, j: int) -> WalkFeatures:
    """a up to frame i, then b from frame j, cross-faded over BLEND_FRAMES frames."""
    n = min(BLEND_FRAMES, a.num_frames - i, b.num_frames - j)
    w = (np.arange(n) + 1) / (n + 1)
    mix = lambda x, y: (1 - w.reshape(-1, *[1] * (x.ndim - 1))) * x + w.reshape(  # noqa: E731
        -1, *[1] * (x.ndim - 1)) * y
    ta, tb = a.tilt[i:i + n].as_quat(), b.tilt[j:j + n].as_quat()
    tb = np.where((np.sum(ta * tb, axis=1) < 0)[:, None], -tb, tb)
    tilt_mid = Rotation.from_quat(mix(ta, tb))
    return WalkFeatures(
        np.vstack([a.step[:i], mix(a.step[i:i + n], b.step[j:j + n]), b.step[j + n:]]),
        np.concatenate([a.turn[:i], mix(a.turn[i:i + n], b.turn[j:j + n]), b.turn[j + n:]]),
        np.concatenate([a.height[:i], mix(a.height[i:i + n], b.height[j:j + n]),
                        b.height[j + n:]]),
        Rotation.concatenate([a.tilt[:i], tilt_mid, b.tilt[j + n:]]),
        np.vstack([a.angles[:i], mix(a.angles[i:i + n], b.angles[j:j + n]), b.angles[j + n:]]),
        a.fps, a.source + b.source)


@dataclass
class Trajectory:
    """A generated root trajectory with joint angles, at the features' frame rate."""

    position: np.ndarray  # (T, 3)
    yaw: np.ndarray  # (T,) heading (rad)
    quat: np.ndarray  # (T, 4) w x y z
    angles: np.ndarray  # (T, J)

    def qpos(self, layout: JointLayout) -> np.ndarray:
        return layout.compose_qpos(self.position, self.quat, self.angles)


def integrate(features: WalkFeatures, start_xy, start_yaw: float, time_scale: np.ndarray,
              yaw_rate=None, phase0: float = 0.0, own_turn: np.ndarray | None = None
              ) -> Trajectory:
    """Replay ``features`` from a start pose. Output frame t samples the features at a phase
    that advances ``time_scale[t]`` source frames per frame; the heading turns by the walk's
    own turn plus an added yaw rate (rad/s): ``yaw_rate`` is an array with one value per
    frame, or a function (t, xy, yaw) -> rate that steers as it goes, or None.
    ``own_turn`` weights the walk's own heading changes per frame (1: as captured, 0: hold
    the heading, for a straight push)."""
    time_scale = np.asarray(time_scale, float)
    T = len(time_scale)
    if isinstance(yaw_rate, np.ndarray) and len(yaw_rate) != T:
        raise ValueError(f"yaw_rate has {len(yaw_rate)} frames, time_scale {T}")
    phase = phase0 + np.concatenate([[0.0], np.cumsum(time_scale[:-1])])
    last = features.num_frames - 1
    if phase[-1] > last:
        raise ValueError(f"the walk has {features.num_frames} frames; the timing needs "
                         f"{phase[-1]:.0f}: chain more clips")
    src = np.arange(features.num_frames)
    at = lambda x: np.stack([np.interp(phase, src, x[:, k]) for k in range(x.shape[1])],  # noqa
                            axis=1)
    step = at(features.step) * time_scale[:, None]
    own_turn = np.interp(phase, src, features.turn) * time_scale * (
        1.0 if own_turn is None else np.asarray(own_turn, float))
    xy = np.empty((T, 2))
    yaw = np.empty(T)
    xy[0], yaw[0] = np.asarray(start_xy, float), float(start_yaw)
    for t in range(T - 1):
        if callable(yaw_rate):
            extra = float(yaw_rate(t, xy[t], yaw[t]))
        elif yaw_rate is None:
            extra = 0.0
        else:
            extra = float(yaw_rate[t])
        c, s_ = np.cos(yaw[t]), np.sin(yaw[t])
        xy[t + 1] = xy[t] + [c * step[t, 0] - s_ * step[t, 1], s_ * step[t, 0] + c * step[t, 1]]
        yaw[t + 1] = yaw[t] + own_turn[t] + extra / features.fps
    height = np.interp(phase, src, features.height)
    tilt = Slerp(src, features.tilt)(phase)
    quat = (_rot_z(yaw) * tilt).as_quat()[:, [3, 0, 1, 2]]
    for t in range(1, T):
        if np.dot(quat[t], quat[t - 1]) < 0:
            quat[t] = -quat[t]
    return Trajectory(np.c_[xy, height], yaw, quat, at(features.angles))
