"""Real walks that can be steered: chaining clips, time warping and heading changes.

A retargeted clip is turned into heading-relative features: per frame, the root's
displacement in its own heading frame, the heading change, the root height, the root
orientation relative to its heading, the joint angles, and where each foot's sole is and
whether it is planted. Features can be chained across clips (a motion-graph transition at
the best-matching pair of frames, blended over a few frames; :func:`chain` draws clips of
one subject, :func:`splice` joins two given clips within given frame ranges, e.g. a walk
into a real turn), mirrored left for right, re-timed (a time scale per output frame) and
re-integrated from any start pose with an added yaw rate.

An added yaw rate bends the path while the legs stay as captured. Turned about the root, as
the generator's first version did, it drags the planted foot round the pelvis (a sole 20 cm
from the pelvis moves 3 mm a frame at half a radian a second, 8 mm at 1.2 rad/s); with
``pivot=True`` the turn is made about the planted foot's sole instead, only while one foot
is planted (none is added in double support, the rest of the stride makes up for it), and
capped at ``max_rate``: the planted foot then twists on the spot and the swing foot lands
in the new direction, as in a real stepping turn. Everything but the added yaw and the time
scale is real motion.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ego_pose_ros.geometry import heading
from ego_pose_ros.humanoid import spec
from ego_pose_ros.humanoid.kinematics import forward_kinematics
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model
from ego_pose_ros.motion.motion import Motion

BLEND_FRAMES = 8
STANCE_SPEED_M_S = 0.6  # a sole slower than this (horizontally) ...
STANCE_HEIGHT_M = 0.06  # ... with its lowest point this close to the floor is planted
FEET = tuple(spec.FOOT_SITES)  # the order of the feet in WalkFeatures.feet: right, left
# Clips with these defects are not used to build takes: they are not clean walks.
EXCLUDED_DEFECTS = ("root_backtracking", "uneven_floor")


def _rot_z(yaw) -> Rotation:
    yaw = np.asarray(yaw, float)
    return Rotation.from_euler("z", yaw[..., None] if yaw.ndim else yaw)


@dataclass
class WalkFeatures:
    """Heading-relative features of a walk, one row per frame (at ``fps``).

    The heading frame is the root's heading (yaw about world z) at the root's position:
    x forward, y left, metres. ``feet`` and ``planted`` may be None (features built by
    hand): a pivoting turn then turns about the root.
    """

    step: np.ndarray  # (T, 2) displacement to the next frame, in the heading frame (m)
    turn: np.ndarray  # (T,) heading change to the next frame (rad)
    height: np.ndarray  # (T,) root height (m)
    tilt: Rotation  # (T,) root orientation relative to its heading
    angles: np.ndarray  # (T, J) joint angles (rad)
    fps: float
    source: list[str]  # the clips used
    feet: np.ndarray | None = None  # (T, 2, 2) sole centre of each foot (FEET order), heading frame
    planted: np.ndarray | None = None  # (T, 2) bool: the foot is planted (slow, on the floor)

    @property
    def num_frames(self) -> int:
        return len(self.turn)

    @classmethod
    def from_motion(cls, motion: Motion, layout: JointLayout,
                    model: mujoco.MjModel | None = None) -> "WalkFeatures":
        """Features of a retargeted (floor-placed) motion; ``model`` (default: the shipped
        humanoid) gives the soles' positions."""
        pos = layout.root_pos(motion.qpos)
        quat = layout.root_quat(motion.qpos)
        yaw = np.unwrap(heading(quat))
        delta = np.diff(pos[:, :2], axis=0)
        step = _rot_z(-yaw[:-1]).apply(np.c_[delta, np.zeros(len(delta))])[:, :2]
        step = np.vstack([step, step[-1:]])
        turn = np.append(np.diff(yaw), 0.0)
        tilt = _rot_z(-yaw) * Rotation.from_quat(quat[:, [1, 2, 3, 0]])
        sites = forward_kinematics(load_model() if model is None else model,
                                   motion.qpos).site_pos[:, layout.foot_site_ids]
        soles = sites.reshape(len(sites), len(FEET), -1, 3)  # (T, foot, point, xyz)
        centre = soles.mean(axis=2)
        speed = np.linalg.norm(np.gradient(centre[..., :2], axis=0), axis=-1) * motion.fps
        planted = (speed < STANCE_SPEED_M_S) & (soles[..., 2].min(axis=2) < STANCE_HEIGHT_M)
        rel = centre - pos[:, None]
        feet = np.stack([_rot_z(-yaw).apply(rel[:, k])[:, :2] for k in range(len(FEET))],
                        axis=1)
        return cls(step, turn, pos[:, 2].copy(), tilt, layout.joint_angles(motion.qpos).copy(),
                   motion.fps, [motion.name], feet, planted)

    def slice(self, start: int, stop: int) -> "WalkFeatures":
        cut = lambda x: None if x is None else x[start:stop]  # noqa: E731
        return WalkFeatures(self.step[start:stop], self.turn[start:stop],
                            self.height[start:stop], self.tilt[start:stop],
                            self.angles[start:stop], self.fps, list(self.source),
                            cut(self.feet), cut(self.planted))

    def mean_speed(self) -> float:
        return float(np.linalg.norm(self.step, axis=1).mean() * self.fps)

    def yaw(self) -> np.ndarray:
        """(T,) the heading relative to frame 0's (rad), from the per-frame turns."""
        return np.concatenate([[0.0], np.cumsum(self.turn[:-1])])


def mirror(features: WalkFeatures, layout: JointLayout) -> WalkFeatures:
    """The walk reflected left for right (world y -> -y): a left turn becomes a right turn.
    Each body takes its partner's hinge angles (central bodies their own), with the x and z
    hinges negated (a rotation reflected in the x-z plane keeps its y angle and reverses its
    x and z angles); the humanoid's left and right sides mirror each other."""
    names = list(layout.joint_names)
    partner = {"l": "r", "r": "l"}
    order, sign = [], []
    for name in names:
        body, axis = name.rsplit("_", 1)
        if body[:2] in ("l_", "r_"):
            body = partner[body[0]] + body[1:]
        order.append(names.index(f"{body}_{axis}"))
        sign.append(1.0 if axis == "y" else -1.0)
    q = features.tilt.as_quat()  # x y z w
    tilt = Rotation.from_quat(q * np.array([-1.0, 1.0, -1.0, 1.0]))
    feet = planted = None
    if features.feet is not None:
        feet = features.feet[:, ::-1] * np.array([1.0, -1.0])
        planted = features.planted[:, ::-1].copy()
    return WalkFeatures(features.step * np.array([1.0, -1.0]), -features.turn,
                        features.height.copy(), tilt, features.angles[:, order] * np.array(sign),
                        features.fps, [f"{s} (mirrored)" for s in features.source], feet, planted)


def _match_cost(a: WalkFeatures, i: int, b: WalkFeatures, j: np.ndarray) -> np.ndarray:
    """Pose distance between frame i of a and frames j of b (angles and their velocities)."""
    va = a.angles[min(i + 1, a.num_frames - 1)] - a.angles[i]
    jn = np.minimum(j + 1, b.num_frames - 1)
    vb = b.angles[jn] - b.angles[j]
    return (np.sum((b.angles[j] - a.angles[i]) ** 2, axis=1)
            + 10.0 * np.sum((vb - va) ** 2, axis=1))


def _best_pair(a: WalkFeatures, i_values, b: WalkFeatures, j_values: np.ndarray,
               default: tuple[int, int]) -> tuple[int, int]:
    """The frame pair (i in i_values, j in j_values) where b best continues a."""
    best = (np.inf, *default)
    for i in i_values:
        cost = _match_cost(a, i, b, j_values)
        k = int(np.argmin(cost))
        if cost[k] < best[0]:
            best = (float(cost[k]), i, int(j_values[k]))
    return best[1], best[2]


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
        i, j = _best_pair(out, range(lo, max(lo + 1, hi)), nxt, cand_j, (hi, 0))
        out = _blend(out, i, nxt, j)
        current = nxt
    return out


def splice(a: WalkFeatures, a_frames: tuple[int, int], b: WalkFeatures,
           b_frames: tuple[int, int]) -> tuple[WalkFeatures, int, int]:
    """a, then b, joined at the best-matching frame pair: i in [a_frames) of a and j in
    [b_frames) of b, blended over BLEND_FRAMES frames. Returns the joined features, i (where
    b starts in them) and j (b's first frame used, so b's frame k is frame i + k - j)."""
    lo, hi = max(0, a_frames[0]), min(a.num_frames - BLEND_FRAMES - 1, a_frames[1])
    j_lo, j_hi = max(0, b_frames[0]), min(b.num_frames - BLEND_FRAMES - 1, b_frames[1])
    if hi <= lo or j_hi <= j_lo:
        raise ValueError(f"splice: empty frame range (a {lo}..{hi} of {a.num_frames}, "
                         f"b {j_lo}..{j_hi} of {b.num_frames})")
    i, j = _best_pair(a, range(lo, hi), b, np.arange(j_lo, j_hi), (lo, j_lo))
    return _blend(a, i, b, j), i, j


def _blend(a: WalkFeatures, i: int, b: WalkFeatures, j: int) -> WalkFeatures:
    """a up to frame i, then b from frame j, cross-faded over BLEND_FRAMES frames."""
    n = min(BLEND_FRAMES, a.num_frames - i, b.num_frames - j)
    w = (np.arange(n) + 1) / (n + 1)
    mix = lambda x, y: (1 - w.reshape(-1, *[1] * (x.ndim - 1))) * x + w.reshape(  # noqa: E731
        -1, *[1] * (x.ndim - 1)) * y
    ta, tb = a.tilt[i:i + n].as_quat(), b.tilt[j:j + n].as_quat()
    tb = np.where((np.sum(ta * tb, axis=1) < 0)[:, None], -tb, tb)
    tilt_mid = Rotation.from_quat(mix(ta, tb))
    feet = planted = None
    if a.feet is not None and b.feet is not None:
        feet = np.concatenate([a.feet[:i], mix(a.feet[i:i + n], b.feet[j:j + n]),
                               b.feet[j + n:]])
        planted = np.concatenate([a.planted[:i], np.where(
            (w < 0.5)[:, None], a.planted[i:i + n], b.planted[j:j + n]), b.planted[j + n:]])
    return WalkFeatures(
        np.vstack([a.step[:i], mix(a.step[i:i + n], b.step[j:j + n]), b.step[j + n:]]),
        np.concatenate([a.turn[:i], mix(a.turn[i:i + n], b.turn[j:j + n]), b.turn[j + n:]]),
        np.concatenate([a.height[:i], mix(a.height[i:i + n], b.height[j:j + n]),
                        b.height[j + n:]]),
        Rotation.concatenate([a.tilt[:i], tilt_mid, b.tilt[j + n:]]),
        np.vstack([a.angles[:i], mix(a.angles[i:i + n], b.angles[j:j + n]), b.angles[j + n:]]),
        a.fps, a.source + b.source, feet, planted)


@dataclass
class Trajectory:
    """A generated root trajectory with joint angles, at the features' frame rate."""

    position: np.ndarray  # (T, 3)
    yaw: np.ndarray  # (T,) heading (rad)
    quat: np.ndarray  # (T, 4) w x y z
    angles: np.ndarray  # (T, J)
    added_yaw: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(T,) the synthesised heading change from each frame to the next (rad; 0: the walk's
    own heading); the last frame's is 0."""

    def qpos(self, layout: JointLayout) -> np.ndarray:
        return layout.compose_qpos(self.position, self.quat, self.angles)


def integrate(features: WalkFeatures, start_xy, start_yaw: float, time_scale: np.ndarray,
              yaw_rate=None, phase0: float = 0.0, own_turn: np.ndarray | None = None,
              pivot: bool = False, max_rate: float | None = None) -> Trajectory:
    """Replay ``features`` from a start pose. Output frame t samples the features at a phase
    that advances ``time_scale[t]`` source frames per frame; the heading turns by the walk's
    own turn plus an added yaw rate (rad/s): ``yaw_rate`` is an array with one value per
    frame, or a function (t, xy, yaw) -> rate that steers as it goes, or None.
    ``own_turn`` weights the walk's own heading changes per frame (1: as captured, 0: hold
    the heading, for a straight push).

    pivot: add the yaw about the planted foot's sole centre instead of the root, only in
        frames where exactly one foot is planted (none in double support), scaled up there
        so that over the take the added yaw is what was asked; a frame where no foot is
        planted turns about the root.
    max_rate: cap (rad/s) on the added yaw rate, after that redistribution.
    """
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
    weight = np.ones(T)
    pivot_foot = np.full(T, -1)  # the foot each frame turns about (-1: the root)
    if pivot and features.feet is not None:
        feet = np.stack([at(features.feet[:, k]) for k in range(len(FEET))], axis=1)
        planted = features.planted[np.clip(np.round(phase).astype(int), 0, last)]
        single = planted.sum(axis=1) == 1
        double = planted.sum(axis=1) == 2
        pivot_foot[single] = np.argmax(planted[single], axis=1)
        if not double.all():
            weight = np.where(double, 0.0, T / (T - double.sum()))
    xy = np.empty((T, 2))
    yaw = np.empty(T)
    added = np.zeros(T)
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
        if not pivot and max_rate is None:  # the seed's turn about the root
            yaw[t + 1] = yaw[t] + own_turn[t] + extra / features.fps
            added[t] = extra / features.fps
            continue
        rate = extra * weight[t + 1]
        if max_rate is not None:
            rate = float(np.clip(rate, -max_rate, max_rate))
        added[t] = rate / features.fps
        yaw[t + 1] = yaw[t] + own_turn[t]
        foot = pivot_foot[t + 1]
        if pivot and foot >= 0 and added[t] != 0.0:
            # Where the walk puts the planted sole next frame stays put: turn about it.
            c, s_ = np.cos(yaw[t + 1]), np.sin(yaw[t + 1])
            f = feet[t + 1, foot]
            sole = xy[t + 1] + [c * f[0] - s_ * f[1], s_ * f[0] + c * f[1]]
            c, s_ = np.cos(added[t]), np.sin(added[t])
            d = xy[t + 1] - sole
            xy[t + 1] = sole + [c * d[0] - s_ * d[1], s_ * d[0] + c * d[1]]
        yaw[t + 1] += added[t]
    height = np.interp(phase, src, features.height)
    tilt = Slerp(src, features.tilt)(phase)
    quat = (_rot_z(yaw) * tilt).as_quat()[:, [3, 0, 1, 2]]
    for t in range(1, T):
        if np.dot(quat[t], quat[t - 1]) < 0:
            quat[t] = -quat[t]
    return Trajectory(np.c_[xy, height], yaw, quat, at(features.angles), added)
