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
v_t (``vio_head``): where VIO puts the camera of the frame being simulated against the
    simulated head camera: the position difference in the simulated heading frame, the
    difference of the optical axes' headings (cos, sin), and the velocity difference in the
    heading frame (VIO's by finite difference of its positions): what the fail-safe's head
    test and fine-tuning's head terms compare, in the state.

The EgoPose baseline sees z_t and phi_t only; ours_rfc sees what ours sees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ego_pose_ros.dynamics.action import get as variant_of
from ego_pose_ros.geometry import up_axes
from ego_pose_ros.humanoid.layout import JointLayout

OBJECT_SLOTS = 3
OBJECT_KINDS = ("chair", "box", "obstacle")
OBJECT_FEATURES = 1 + len(OBJECT_KINDS) + 3 + 2 + 3
VIO_FEATURES = 3 + 2 + 3


# Every function below takes one sample or a batch: arrays with any leading dimensions
# (..., n). The training environment computes all of a worker's environments in one pass; the
# node and evaluation pass one sample through the same code.

# products of quaternion components (w x y z), as indices into the flattened 4 x 4 outer product
_W, _X, _Y, _Z = range(4)
_FIRST = np.array([4 * _Y + _Y, 4 * _X + _Y, 4 * _X + _Z, 4 * _Y + _Z, 4 * _X + _X])
_SECOND = np.array([4 * _Z + _Z, 4 * _W + _Z, 4 * _W + _Y, 4 * _W + _X, 4 * _Y + _Y])
_SIGN = np.array([1.0, 1.0, -1.0, 1.0, 1.0])


def _yaw_and_tilt(quat_wxyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(..., 4) -> heading of the body x axis (...), and gravity (0, 0, -1) in the body frame
    (..., 3), from the rotation matrix entries of the unit quaternion:
    r00 = 1 - 2 (y^2 + z^2), r10 = 2 (x y + w z), and gravity = -(r20, r21, r22) with
    r20 = 2 (x z - w y), r21 = 2 (y z + w x), r22 = 1 - 2 (x^2 + y^2)."""
    q = np.asarray(quat_wxyz, float)
    products = (q[..., :, None] * q[..., None, :]).reshape(*q.shape[:-1], 16)
    t = 2 * (products[..., _FIRST] + _SIGN * products[..., _SECOND])
    gravity = np.empty(q.shape[:-1] + (3,))
    gravity[..., 0] = -t[..., 2]
    gravity[..., 1] = -t[..., 3]
    gravity[..., 2] = -(1 - t[..., 4])
    return np.arctan2(t[..., 1], 1 - t[..., 0]), gravity


def _turned(v: np.ndarray, c, s) -> np.ndarray:
    """(..., 3) world vectors in the frame turned about the vertical by the heading whose
    cosine and sine are ``c`` and ``s`` (broadcast against ``v[..., 0]``)."""
    v = np.asarray(v, float)
    out = v.copy()
    x, y = v[..., 0], v[..., 1]
    out[..., 0] = c * x + s * y
    out[..., 1] = -s * x + c * y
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
    vio_head: bool = False  # the VIO camera against the simulated head camera (v_t)

    def __post_init__(self):
        variant_of(self.variant)  # refuses an unknown variant, naming the known ones

    @property
    def humanoid_dim(self) -> int:
        return 1 + 3 + self.num_joints + 3 + 3 + self.num_joints + 3 * (self.num_bodies - 1)

    @property
    def object_dim(self) -> int:
        return OBJECT_SLOTS * OBJECT_FEATURES if variant_of(self.variant).residual else 0

    @property
    def kinematic_dim(self) -> int:
        if not variant_of(self.variant).residual:
            return 0
        return 1 + 3 + 3 * self.num_joints + 3 + 1 + (5 if self.root_target else 0)

    @property
    def vio_dim(self) -> int:
        return VIO_FEATURES if self.vio_head and variant_of(self.variant).residual else 0

    def parts(self) -> dict[str, slice]:
        """name -> slice of the flat vector (z, phi, o, q_bar, v; the last three for ours
        only, v last so that a layout with it extends one without)."""
        out, start = {}, 0
        for name, dim in (("z", self.humanoid_dim), ("phi", self.phi_dim),
                          ("o", self.object_dim), ("q_bar", self.kinematic_dim),
                          ("v", self.vio_dim)):
            if dim:
                out[name] = slice(start, start + dim)
                start += dim
        return out

    @property
    def dim(self) -> int:
        return (self.humanoid_dim + self.phi_dim + self.object_dim + self.kinematic_dim
                + self.vio_dim)

    def describe(self) -> dict:
        return {"variant": self.variant, "num_joints": self.num_joints,
                "num_bodies": self.num_bodies, "phi_dim": self.phi_dim,
                "root_target": self.root_target, "vio_head": self.vio_head,
                "parts": {k: [v.start, v.stop] for k, v in self.parts().items()}}


@dataclass
class ObjectState:
    """One simulated object as the policy sees it."""

    kind: str
    centre: np.ndarray  # (3,) world, bounding-box centre
    yaw: float
    half: np.ndarray  # (3,) bounding-box half sizes


_NO_KIND = np.zeros(len(OBJECT_KINDS))
_KIND_ONE_HOT = {k: np.eye(len(OBJECT_KINDS))[i] for i, k in enumerate(OBJECT_KINDS)}


@dataclass
class ObjectBatch:
    """The objects of N samples, padded to the most objects M any sample has."""

    present: np.ndarray  # (N, M) bool
    kind: np.ndarray  # (N, M, len(OBJECT_KINDS)) one-hot (zeros for another kind)
    centre: np.ndarray  # (N, M, 3)
    yaw: np.ndarray  # (N, M)
    half: np.ndarray  # (N, M, 3)

    @classmethod
    def from_lists(cls, objects: list[list[ObjectState]]) -> "ObjectBatch":
        n, m = len(objects), max((len(o) for o in objects), default=0)
        out = cls(np.zeros((n, m), bool), np.zeros((n, m, len(OBJECT_KINDS))),
                  np.zeros((n, m, 3)), np.zeros((n, m)), np.zeros((n, m, 3)))
        for i, objs in enumerate(objects):
            for j, o in enumerate(objs):
                out.present[i, j] = True
                out.kind[i, j] = _KIND_ONE_HOT.get(o.kind, _NO_KIND)
                out.centre[i, j] = o.centre
                out.yaw[i, j] = o.yaw
                out.half[i, j] = o.half
        return out


def humanoid_features(layout: JointLayout, qpos: np.ndarray, qvel: np.ndarray,
                      body_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """z_t (..., humanoid_dim), and the root heading (...) for the other parts. ``qpos``
    (..., nq), ``qvel`` (..., nv), ``body_pos`` (..., B, 3)."""
    rq, rv = layout.root_qpos, layout.root_qvel
    root = qpos[..., rq:rq + 3]
    yaw, gravity = _yaw_and_tilt(qpos[..., rq + 3:rq + 7])
    # the root's linear velocity and every other body's offset from the root, turned at once
    vectors = np.concatenate([qvel[..., None, rv:rv + 3], body_pos[..., 1:, :]
                              - root[..., None, :]], axis=-2)
    vectors = _turned(vectors, np.cos(yaw)[..., None], np.sin(yaw)[..., None])
    ang = qvel[..., rv + 3:rv + 6]
    return np.concatenate([root[..., 2:3], gravity, qpos[..., layout.joint_qpos],
                           vectors[..., 0, :], ang, qvel[..., layout.joint_qvel],
                           vectors[..., 1:, :].reshape(*vectors.shape[:-2], -1)],
                          axis=-1), yaw


def object_features(objects: ObjectBatch, root: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """o_t (N, object_dim): the OBJECT_SLOTS nearest objects of each sample, nearest first
    (ties in the objects' order). ``root`` (N, 3), ``yaw`` (N,)."""
    n, m = objects.present.shape
    out = np.zeros((n, OBJECT_SLOTS, OBJECT_FEATURES))
    if m:
        dist = np.hypot(objects.centre[..., 0] - root[:, None, 0],
                        objects.centre[..., 1] - root[:, None, 1])
        order = np.argsort(np.where(objects.present, dist, np.inf), axis=1,
                           kind="stable")[:, :OBJECT_SLOTS]
        samples = np.arange(n)[:, None]

        def pick(a):
            return a[samples, order]

        k, slots = len(OBJECT_KINDS), order.shape[1]
        present = pick(objects.present)
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        d = wrap_angle(pick(objects.yaw) - yaw[:, None])
        rows = out[:, :slots]
        rows[..., 0] = 1.0
        rows[..., 1:1 + k] = pick(objects.kind)
        rows[..., 1 + k:4 + k] = _turned(pick(objects.centre) - root[:, None, :], c, s)
        rows[..., 4 + k] = np.cos(d)
        rows[..., 5 + k] = np.sin(d)
        rows[..., 6 + k:9 + k] = pick(objects.half)
        rows[~present] = 0.0  # empty slots are zeros
    return out.reshape(n, -1)


def kinematic_features(layout: JointLayout, kin_qpos: np.ndarray, kin_prev: np.ndarray | None,
                       kin_joint_vel: np.ndarray, sim_angles: np.ndarray, fps: float,
                       sim_root: np.ndarray | None = None,
                       sim_yaw: np.ndarray | None = None) -> np.ndarray:
    """The q_bar part (..., kinematic_dim); with ``sim_root`` and ``sim_yaw``, also the
    kinematic root relative to the simulated one."""
    rq = layout.root_qpos
    root = kin_qpos[..., rq:rq + 3]
    angles = kin_qpos[..., layout.joint_qpos]
    if kin_prev is None:
        yaw, gravity = _yaw_and_tilt(kin_qpos[..., rq + 3:rq + 7])
        lin, yaw_rate = np.zeros(root.shape), np.zeros(yaw.shape)
    else:
        yaws, gravities = _yaw_and_tilt(np.stack([kin_qpos[..., rq + 3:rq + 7],
                                                  kin_prev[..., rq + 3:rq + 7]]))
        yaw, prev_yaw, gravity = yaws[0], yaws[1], gravities[0]
        lin = _turned((root - kin_prev[..., rq:rq + 3]) * fps, np.cos(yaw), np.sin(yaw))
        yaw_rate = wrap_angle(yaw - prev_yaw) * fps
    parts = [root[..., 2:3], gravity, angles, angles - sim_angles, kin_joint_vel, lin,
             yaw_rate[..., None]]
    if sim_root is not None:
        d = wrap_angle(yaw - sim_yaw)
        parts += [_turned(root - sim_root, np.cos(sim_yaw), np.sin(sim_yaw)),
                  np.cos(d)[..., None], np.sin(d)[..., None]]
    return np.concatenate(parts, axis=-1)


def vio_features(head: np.ndarray, vio: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """v_t (N, VIO_FEATURES): ``head`` and ``vio`` (N, 9), each a camera's position, optical
    axis and linear velocity (world); ``yaw`` (N,) the simulated root heading."""
    c, s = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
    both = _turned(np.stack([vio[..., 0:3] - head[..., 0:3], vio[..., 6:9] - head[..., 6:9]],
                            axis=-2), c, s)
    d = wrap_angle(np.arctan2(vio[..., 4], vio[..., 3]) - np.arctan2(head[..., 4], head[..., 3]))
    return np.concatenate([both[..., 0, :], np.cos(d)[..., None], np.sin(d)[..., None],
                           both[..., 1, :]], axis=-1)


def vio_camera(position: np.ndarray, quat_wxyz: np.ndarray, prev_position: np.ndarray | None,
               fps: float = 30.0) -> np.ndarray:
    """(..., 9) a VIO camera pose as :func:`vio_features` takes it: position, optical axis
    (the camera's z, ROS optical axes) and velocity by finite difference from the previous
    frame's position (none: zero)."""
    position = np.asarray(position, float)
    vel = np.zeros(position.shape) if prev_position is None else \
        (position - np.asarray(prev_position, float)) * fps
    return np.concatenate([position, up_axes(quat_wxyz), vel], axis=-1)


def observations(obs_layout: ObservationLayout, layout: JointLayout, qpos, qvel, body_pos,
                 phi, objects: ObjectBatch | None = None, kin_qpos=None, kin_prev=None,
                 kin_joint_vel=None, fps: float = 30.0, head=None, vio=None) -> np.ndarray:
    """s_t of N samples at once, (N, dim) float32: ``qpos`` (N, nq), ``qvel`` (N, nv),
    ``body_pos`` (N, B, 3), ``phi`` (N, phi_dim), and for ours the objects and the kinematic
    targets (N, nq), (N, nq) or None, (N, J); with ``vio_head`` the simulated head camera
    and the VIO camera, (N, 9) each (:func:`vio_features`; VIO None: no difference)."""
    z, yaw = humanoid_features(layout, qpos, qvel, body_pos)
    parts = [z, np.asarray(phi, float)]
    if variant_of(obs_layout.variant).residual:
        root = qpos[..., layout.root_qpos:layout.root_qpos + 3]
        parts.append(object_features(objects or ObjectBatch.from_lists([[]] * len(qpos)),
                                     root, yaw))
        parts.append(kinematic_features(
            layout, kin_qpos, kin_prev, kin_joint_vel, qpos[..., layout.joint_qpos], fps,
            *((root, yaw) if obs_layout.root_target else (None, None))))
        if obs_layout.vio_dim:
            head = np.asarray(head, float)
            parts.append(vio_features(head, head if vio is None else np.asarray(vio, float),
                                      yaw))
    out = np.concatenate(parts, axis=-1).astype(np.float32)
    if out.shape[-1] != obs_layout.dim:
        raise ValueError(f"observation has {out.shape[-1]} values, the layout expects "
                         f"{obs_layout.dim}")
    return out


def observation(obs_layout: ObservationLayout, layout: JointLayout, qpos, qvel, body_pos,
                phi, objects: list[ObjectState] | None = None, kin_qpos=None, kin_prev=None,
                kin_joint_vel=None, fps: float = 30.0, head=None, vio=None) -> np.ndarray:
    """s_t of one sample, (dim,) float32 (:func:`observations` of a batch of one)."""
    def one(x):
        return None if x is None else np.asarray(x, float)[None]

    return observations(obs_layout, layout, one(qpos), one(qvel), one(body_pos), one(phi),
                        ObjectBatch.from_lists([list(objects or [])]), one(kin_qpos),
                        one(kin_prev), one(kin_joint_vel), fps, one(head), one(vio))[0]
