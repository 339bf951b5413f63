"""The policy's state s_t = <z_t, phi_t, o_t, q_bar_t>, as a typed flat vector.

Every part is expressed so that it does not depend on where the person stands or which way
they face (positions relative to the simulated root, in its heading frame), so that the
policy generalises over the room:

z_t (humanoid, simulated): root height; gravity in the root frame (tilt); hinge angles; root
    linear velocity (heading frame); root angular velocity (root frame); hinge velocities;
    every non-root body's position relative to the root (heading frame).
phi_t: the regressor's visual context (its LSTM output for the frame).
o_t (objects): the OBJECT_SLOTS objects nearest to the root, each as present, kind one-hot
    (chair, box, obstacle), bounding-box centre relative to the root (heading frame), yaw
    relative to the root heading (cos, sin), bounding-box half sizes; empty slots are zeros.
q_bar_t (kinematic target of the frame being simulated): root height; gravity in the
    kinematic root frame; hinge angles; hinge angles minus the simulated ones; root linear
    velocity in its heading frame and yaw rate, by finite difference of the kinematic root
    (what the topics carry); hinge velocities; and (``root_target``) where the kinematic root
    is relative to the simulated one: its position in the simulated heading frame and the
    heading difference (cos, sin), so that the simulation can follow the target's trajectory
    and not only its local motion.

The EgoPose baseline sees z_t and phi_t only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ego_pose_ros.humanoid.layout import JointLayout

OBJECT_SLOTS = 3
OBJECT_KINDS = ("chair", "box", "obstacle")
OBJECT_FEATURES = 1 + len(OBJECT_KINDS) + 3 + 2 + 3
VARIANTS = ("ours", "egopose")


def _yaw_and_tilt(quat_wxyz: np.ndarray) -> tuple[float, np.ndarray]:
    """Heading of the body x axis, and gravity (0, 0, -1) in the body frame."""
    w, x, y, z = quat_wxyz
    # rotation matrix columns from the unit quaternion
    r00 = 1 - 2 * (y * y + z * z)
    r10 = 2 * (x * y + w * z)
    gravity = -np.array([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])
    return float(np.arctan2(r10, r00)), gravity


def _to_heading(v: np.ndarray, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.array(v, float, copy=True)
    out[..., 0] = c * v[..., 0] + s * v[..., 1]
    out[..., 1] = -s * v[..., 0] + c * v[..., 1]
    return out


def wrap_angle(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


@dataclass(frozen=True)
class ObservationLayout:
    """Where each part of s_t lives in the flat observation."""

    variant: str
    num_joints: int
    num_bodies: int
    phi_dim: int
    root_target: bool = True  # checkpoints from before it have no such part

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, found {self.variant!r}")

    @property
    def humanoid_dim(self) -> int:
        return 1 + 3 + self.num_joints + 3 + 3 + self.num_joints + 3 * (self.num_bodies - 1)

    @property
    def object_dim(self) -> int:
        return OBJECT_SLOTS * OBJECT_FEATURES if self.variant == "ours" else 0

    @property
    def kinematic_dim(self) -> int:
        if self.variant != "ours":
            return 0
        return 1 + 3 + 3 * self.num_joints + 3 + 1 + (5 if self.root_target else 0)

    def parts(self) -> dict[str, slice]:
        """name -> slice of the flat vector (z, phi, o, q_bar; the last two for ours only)."""
        out, start = {}, 0
        for name, dim in (("z", self.humanoid_dim), ("phi", self.phi_dim),
                          ("o", self.object_dim), ("q_bar", self.kinematic_dim)):
            if dim:
                out[name] = slice(start, start + dim)
                start += dim
        return out

    @property
    def dim(self) -> int:
        return self.humanoid_dim + self.phi_dim + self.object_dim + self.kinematic_dim

    def describe(self) -> dict:
        return {"variant": self.variant, "num_joints": self.num_joints,
                "num_bodies": self.num_bodies, "phi_dim": self.phi_dim,
                "root_target": self.root_target,
                "parts": {k: [v.start, v.stop] for k, v in self.parts().items()}}


@dataclass
class ObjectState:
    """One simulated object as the policy sees it."""

    kind: str
    centre: np.ndarray  # (3,) world, bounding-box centre
    yaw: float
    half: np.ndarray  # (3,) bounding-box half sizes


def humanoid_features(layout: JointLayout, qpos: np.ndarray, qvel: np.ndarray,
                      body_pos: np.ndarray) -> tuple[np.ndarray, float]:
    """z_t, and the root heading (for the other parts)."""
    root = qpos[layout.root_qpos:layout.root_qpos + 3]
    yaw, gravity = _yaw_and_tilt(qpos[layout.root_qpos + 3:layout.root_qpos + 7])
    lin = _to_heading(qvel[layout.root_qvel:layout.root_qvel + 3], yaw)
    ang = qvel[layout.root_qvel + 3:layout.root_qvel + 6]
    rel = _to_heading(body_pos[1:] - root, yaw)
    return np.concatenate([[root[2]], gravity, qpos[layout.joint_qpos], lin, ang,
                           qvel[layout.joint_qvel], rel.ravel()]), yaw


def object_features(objects: list[ObjectState], root: np.ndarray, yaw: float) -> np.ndarray:
    out = np.zeros((OBJECT_SLOTS, OBJECT_FEATURES))
    if objects:
        dist = [np.hypot(*(o.centre[:2] - root[:2])) for o in objects]
        for slot, i in enumerate(np.argsort(dist)[:OBJECT_SLOTS]):
            o = objects[i]
            kind = np.zeros(len(OBJECT_KINDS))
            if o.kind in OBJECT_KINDS:
                kind[OBJECT_KINDS.index(o.kind)] = 1.0
            d = wrap_angle(o.yaw - yaw)
            out[slot] = np.concatenate([[1.0], kind, _to_heading(o.centre - root, yaw),
                                        [np.cos(d), np.sin(d)], o.half])
    return out.ravel()


def kinematic_features(layout: JointLayout, kin_qpos: np.ndarray, kin_prev: np.ndarray | None,
                       kin_joint_vel: np.ndarray, sim_angles: np.ndarray, fps: float,
                       sim_root: np.ndarray | None = None,
                       sim_yaw: float | None = None) -> np.ndarray:
    """The q_bar part; with ``sim_root`` and ``sim_yaw``, also the kinematic root relative to
    the simulated one."""
    root = kin_qpos[layout.root_qpos:layout.root_qpos + 3]
    yaw, gravity = _yaw_and_tilt(kin_qpos[layout.root_qpos + 3:layout.root_qpos + 7])
    angles = kin_qpos[layout.joint_qpos]
    if kin_prev is None:
        lin, yaw_rate = np.zeros(3), 0.0
    else:
        prev_yaw, _ = _yaw_and_tilt(kin_prev[layout.root_qpos + 3:layout.root_qpos + 7])
        lin = _to_heading((root - kin_prev[layout.root_qpos:layout.root_qpos + 3]) * fps, yaw)
        yaw_rate = float(wrap_angle(yaw - prev_yaw)) * fps
    parts = [[root[2]], gravity, angles, angles - sim_angles, kin_joint_vel, lin, [yaw_rate]]
    if sim_root is not None:
        d = float(wrap_angle(yaw - sim_yaw))
        parts += [_to_heading(root - sim_root, sim_yaw), [np.cos(d), np.sin(d)]]
    return np.concatenate(parts)


def observation(obs_layout: ObservationLayout, layout: JointLayout, qpos, qvel, body_pos,
                phi, objects=None, kin_qpos=None, kin_prev=None, kin_joint_vel=None,
                fps: float = 30.0) -> np.ndarray:
    z, yaw = humanoid_features(layout, qpos, qvel, body_pos)
    parts = [z, np.asarray(phi, float)]
    if obs_layout.variant == "ours":
        root = qpos[layout.root_qpos:layout.root_qpos + 3]
        parts.append(object_features(objects or [], root, yaw))
        parts.append(kinematic_features(
            layout, kin_qpos, kin_prev, kin_joint_vel, qpos[layout.joint_qpos], fps,
            *((root, yaw) if obs_layout.root_target else (None, None))))
    out = np.concatenate(parts).astype(np.float32)
    if out.shape != (obs_layout.dim,):
        raise ValueError(f"observation has {out.shape[0]} values, the layout expects "
                         f"{obs_layout.dim}")
    return out
