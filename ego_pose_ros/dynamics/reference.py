"""What the policy environment needs of one take, as arrays at 30 fps, computed once.

A :class:`TakeReference` holds the ground truth (qpos, qvel and the quantities the rewards
compare: each body's rotation relative to its parent, end effectors relative to the root), the
kinematic targets the shipped regressor gives for the take (as at test time: PoseReg run on
the take's flow from the first frame's true root position and heading), the visual context
phi_t, and the objects (descriptions, and the true pose of each object at every frame).

``load_references`` builds them for a split and keeps each in
``<data>/cache/policy/<kinematic checkpoint digest>/<take>.npz``, so training workers and
evaluation read small files instead of decoding images again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from tqdm import tqdm

from ego_pose_ros import recording as rec
from ego_pose_ros.atomic import save_arrays_atomic
from ego_pose_ros.dataset.reader import TakeData, read_take, take_paths
from ego_pose_ros.geometry import heading, object_yaw
from ego_pose_ros.humanoid.kinematics import finite_difference_qvel
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model
from ego_pose_ros.humanoid.placement import place_on_cameras
from ego_pose_ros.kinematic.flow import cached_flow
from ego_pose_ros.kinematic.infer import (DEFAULT_CHECKPOINT, KinematicEstimator, check_anchor,
                                          take_targets)
from ego_pose_ros.scene.markers import marker_tracks

FPS = 30.0
TARGETS = ("kinematic", "truth")  # what a policy tracks: the regressor's poses, or the truth


@dataclass
class TakeReference:
    take_id: str
    action: str
    objects: list[dict]  # SceneObject descriptions, true poses at frame 0
    gt_qpos: np.ndarray  # (T, nq)
    gt_qvel: np.ndarray  # (T, nv), MuJoCo convention (root angular velocity in the body frame)
    gt_local_quat: np.ndarray  # (T, B-1, 4) x y z w: each non-root body relative to its parent
    gt_ee: np.ndarray  # (T, E, 3) end effectors relative to the root, in its heading frame
    kin_qpos: np.ndarray  # (T, nq) kinematic pose q_bar_t
    kin_joint_vel: np.ndarray  # (T, J) kinematic joint velocities
    phi: np.ndarray  # (T, H) visual context
    object_position: dict[str, np.ndarray]  # name -> (T, 3) true pose per frame
    object_quat: dict[str, np.ndarray]  # name -> (T, 4) w x y z
    vio_position: np.ndarray  # (T, 3) VIO camera position at each image, world
    vio_quat: np.ndarray  # (T, 4) w x y z, world <- camera (ROS optical axes)

    @property
    def num_frames(self) -> int:
        return len(self.gt_qpos)

    def true_object_tracks(self) -> dict[str, np.ndarray]:
        """name -> (T, 4) each object's true position and yaw per frame, in the form of the
        marker estimator's tracks (object_estimates)."""
        return {n: np.c_[p, object_yaw(self.object_quat[n])]
                for n, p in self.object_position.items()}

    def with_true_targets(self, layout) -> "TakeReference":
        """The same take with the ground truth as its kinematic targets: what PD tracking of
        the truth (the benchmark's ground_truth row) and imitation training (``targets:
        truth``) follow. The visual context and VIO stay those of the recording."""
        return dataclasses.replace(self, kin_qpos=self.gt_qpos.copy(),
                                   kin_joint_vel=layout.joint_velocities(self.gt_qvel).copy())

    def with_stale_targets(self, layout: JointLayout, model: mujoco.MjModel, first: int,
                           last: int) -> "TakeReference":
        """The same take with its kinematic targets stalled from frame ``first`` to ``last``
        (inclusive): each of those frames holds frame ``first``'s pose, placed on its own VIO
        camera pose (placement.at_camera), with zero hinge velocities; what a regressor that
        stops following the person gives, once placed on VIO (EnvConfig.stale_target_fraction).
        The truth, the visual context and VIO stay the recording's."""
        if not 0 <= first <= last < self.num_frames:
            raise ValueError(f"a stale window must lie in [0, {self.num_frames - 1}], found "
                             f"[{first}, {last}]")
        n = last - first + 1
        kin_qpos, kin_vel = self.kin_qpos.copy(), self.kin_joint_vel.copy()
        kin_qpos[first:last + 1] = place_on_cameras(
            layout, model, np.repeat(self.kin_qpos[first][None], n, axis=0),
            self.vio_position[first:last + 1], self.vio_quat[first:last + 1])
        kin_vel[first:last + 1] = 0.0
        return dataclasses.replace(self, kin_qpos=kin_qpos, kin_joint_vel=kin_vel)

    def save(self, path: Path) -> None:
        arrays = {k: getattr(self, k) for k in ("gt_qpos", "gt_qvel", "gt_local_quat", "gt_ee",
                                                "kin_qpos", "kin_joint_vel", "phi",
                                                "vio_position", "vio_quat")}
        for name in self.object_position:
            arrays[f"objpos__{name}"] = self.object_position[name]
            arrays[f"objquat__{name}"] = self.object_quat[name]
        meta = json.dumps({"take_id": self.take_id, "action": self.action,
                           "objects": self.objects})
        save_arrays_atomic(path, {"meta": np.array(meta), **arrays}, compressed=True)

    @classmethod
    def load(cls, path: Path) -> "TakeReference":
        with np.load(path) as z:
            meta = json.loads(str(z["meta"]))
            pos = {k.split("__", 1)[1]: z[k] for k in z.files if k.startswith("objpos__")}
            quat = {k.split("__", 1)[1]: z[k] for k in z.files if k.startswith("objquat__")}
            return cls(meta["take_id"], meta["action"], meta["objects"], z["gt_qpos"],
                       z["gt_qvel"], z["gt_local_quat"], z["gt_ee"], z["kin_qpos"],
                       z["kin_joint_vel"], z["phi"], pos, quat, z["vio_position"],
                       z["vio_quat"])


_YZX, _ZXY = np.array([1, 2, 0]), np.array([2, 0, 1])


def local_body_quats(model: mujoco.MjModel, layout: JointLayout, xquat: np.ndarray) -> np.ndarray:
    """(..., nbody, 4) world body quaternions (w x y z) -> (..., B-1, 4) x y z w rotations of
    the humanoid's non-root bodies relative to their parents (parent^-1 * body).

    Written out with numpy rather than scipy's Rotation: it runs at every control step of
    training, where Rotation's per-call overhead was 20% of the step (cProfile)."""
    ids = layout.body_ids[1:]
    b = xquat[..., ids, :]
    p = xquat[..., model.body_parentid[ids], :]
    pw, pv = p[..., :1], -p[..., 1:]  # conjugate of the parent
    bw, bv = b[..., :1], b[..., 1:]
    out = np.empty(b.shape)
    out[..., 3:] = pw * bw - (pv * bv).sum(axis=-1, keepdims=True)
    cross = pv[..., _YZX] * bv[..., _ZXY] - pv[..., _ZXY] * bv[..., _YZX]
    out[..., :3] = pw * bv + bw * pv + cross
    return out


def root_relative(points: np.ndarray, root_pos: np.ndarray, root_quat: np.ndarray) -> np.ndarray:
    """(..., P, 3) world points -> relative to the root, in the root's heading frame."""
    yaw = heading(root_quat)
    c, s = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
    d = points - root_pos[..., None, :]
    out = np.empty(d.shape)
    out[..., 0] = c * d[..., 0] + s * d[..., 1]
    out[..., 1] = -s * d[..., 0] + c * d[..., 1]
    out[..., 2] = d[..., 2]
    return out


def ground_truth_arrays(model: mujoco.MjModel, layout: JointLayout, qpos: np.ndarray):
    """(local quats (T, B-1, 4), end effectors (T, E, 3)) of a qpos sequence."""
    data = mujoco.MjData(model)
    xquat = np.empty((len(qpos), model.nbody, 4))
    ee = np.empty((len(qpos), len(layout.end_effector_ids), 3))
    for t, q in enumerate(qpos):
        data.qpos[:layout.nq] = q
        mujoco.mj_kinematics(model, data)
        xquat[t] = data.xquat
        ee[t] = data.xpos[layout.end_effector_ids]
    return (local_body_quats(model, layout, xquat),
            root_relative(ee, layout.root_pos(qpos), layout.root_quat(qpos)))


def build_reference(take: TakeData, model: mujoco.MjModel, layout: JointLayout, estimator,
                    flows: np.ndarray, anchor: str = "vio") -> TakeReference:

    kin_qpos, states, phi = take_targets(estimator, flows, take.qpos[0], take.vio_position,
                                         take.vio_quat_wxyz, anchor)
    local, ee = ground_truth_arrays(model, layout, take.qpos)
    return TakeReference(
        take.take_id, take.action, list(take.info.get("objects", [])),
        take.qpos, finite_difference_qvel(model, take.qpos, 1.0 / FPS), local, ee,
        kin_qpos, states[:, estimator.sl.joint_vel], phi.astype(np.float32),
        {n: np.asarray(o["position"], float) for n, o in take.objects.items()},
        {n: np.asarray(o["quat_wxyz"], float) for n, o in take.objects.items()},
        np.asarray(take.vio_position, float), np.asarray(take.vio_quat_wxyz, float))


def checkpoint_digest(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:12]


def reference_paths(data_dir: str | Path, split: str | None, kinematic: str | Path | None = None,
                    progress: bool = False, split_key: str = "split",
                    anchor: str = "vio") -> list[Path]:
    """The cached reference of every take of a split ("train", "test" or None for all, of the
    manifest's ``split_key``), computed where missing, its kinematic targets anchored as
    ``anchor`` says (kinematic/infer.py)."""

    data_dir = Path(data_dir)
    kinematic = Path(kinematic or DEFAULT_CHECKPOINT)
    cache = data_dir / "cache" / "policy" / f"{checkpoint_digest(kinematic)}-{check_anchor(anchor)}"
    takes = take_paths(data_dir, split, split_key)
    if not takes:
        raise ValueError(f"{data_dir}: no takes in split {split or 'all'!r} ({split_key})")
    out, model, layout, estimator = [], None, None, None
    for path in tqdm(takes, unit="take", desc="references", disable=not progress):
        target = cache / f"{path.name}.npz"
        if not target.is_file():
            if estimator is None:
                model = load_model()
                layout = JointLayout.from_model(model)
                estimator = KinematicEstimator.from_checkpoint(kinematic, layout)
            take = read_take(path, layout, images=False)
            flows = cached_flow(path, data_dir / "cache" / "flow")
            build_reference(take, model, layout, estimator, flows, anchor).save(target)
        out.append(target)
    return out


# raised when what marker_tracks computes changes, so that a cache of an earlier one is not
# read: 2, objects on the floor; 3, upright sightings, a fixed object's nearest kept
# (scene/markers.py, ObjectTracker)
OBJECT_TRACKS_VERSION = 3


def object_estimates(path: Path, layout: JointLayout, cache_dir: Path) -> dict[str, np.ndarray]:
    """:func:`marker_tracks` of a take, kept in ``cache_dir``."""
    target = cache_dir / f"{path.name}.objects-v{OBJECT_TRACKS_VERSION}.npz"
    if target.is_file():
        with np.load(target) as z:
            return {k: z[k] for k in z.files}
    take = read_take(path, layout, images=False)
    K = np.asarray(take.camera["K"], float).reshape(3, 3)
    out = marker_tracks(take.info.get("objects", []), (im for _, im in rec.iter_images(path)), K,
                        take.vio_position, take.vio_quat_wxyz)
    save_arrays_atomic(target, out)
    return out
