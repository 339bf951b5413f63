"""What fine-tuning needs of a recording, from its sensors only (dynamics/finetune.py): the
kinematic targets placed on VIO, the markers' object estimates, the VIO head trajectory, and
the velocity gap behind lambda_t (and its distribution over a data set's takes, ``ego_pose
finetune-lambda``)."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ego_pose_ros import recording as rec
from ego_pose_ros.dataset.reader import read_take, take_paths, vio_at_images
from ego_pose_ros.dataset.record import head_camera_track
from ego_pose_ros.dynamics import reward as rw
from ego_pose_ros.dynamics.reward import SEED_LAMBDA_SCALE
from ego_pose_ros.dynamics.reference import FPS, TakeReference, ground_truth_arrays, reference_paths
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model
from ego_pose_ros.humanoid.placement import place_on_cameras
from ego_pose_ros.kinematic.flow import flow_sequence
from ego_pose_ros.kinematic.infer import KinematicEstimator, MeanPoseReference, take_targets
from ego_pose_ros.scene.markers import marker_tracks



@dataclass
class RecordingTarget:
    """What fine-tuning needs of one recording, computed from its sensors only; the loop's
    targets (dynamics/loop.py), so that the take is tuned and scored on the same arrays."""

    take_id: str
    objects: list[dict]  # descriptions as the recording gives them
    tracks: dict[str, np.ndarray]  # name -> (T, 4) marker estimate: position, yaw (NaN: unseen)
    kin_qpos: np.ndarray  # (T, nq), each frame placed on VIO
    kin_joint_vel: np.ndarray  # (T, J)
    phi: np.ndarray  # (T, H)
    kin_local_quat: np.ndarray  # (T, B-1, 4) x y z w
    vio_position: np.ndarray  # (T, 3) camera, world
    vio_quat: np.ndarray  # (T, 4) w x y z
    vio_linear_velocity: np.ndarray  # (T, 3) camera frame
    velocity_gap: np.ndarray  # (T,) |h_lv_hat - h_lv|^2, (m/s)^2: the regressor against VIO

    @property
    def num_frames(self) -> int:
        return len(self.kin_qpos)

    def lam(self, scale: float = SEED_LAMBDA_SCALE) -> np.ndarray:
        """lambda_t of every frame (T,)."""
        return rw.confidence(self.velocity_gap, scale)

    def save(self, path: Path) -> None:
        arrays = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                  if isinstance(getattr(self, f.name), np.ndarray)}
        arrays.update({f"track/{n}": v for n, v in self.tracks.items()})
        np.savez(path, meta=np.array(json.dumps({"take_id": self.take_id,
                                                 "objects": self.objects})), **arrays)

    @classmethod
    def load(cls, path: Path) -> "RecordingTarget":
        with np.load(path) as z:
            meta = json.loads(str(z["meta"]))
            tracks = {k.split("/", 1)[1]: z[k] for k in z.files if k.startswith("track/")}
            arrays = {k: z[k] for k in z.files if k != "meta" and not k.startswith("track/")}
        return cls(meta["take_id"], meta["objects"], tracks, **arrays)


def velocity_gap(model, layout: JointLayout, dead_reckoned_qpos: np.ndarray,
                 vio_linear_velocity: np.ndarray) -> np.ndarray:
    """(T,) |h_lv_hat - h_lv|^2: the head camera's linear velocity (camera frame) of the
    regressor's dead-reckoned pose against VIO's (reward.velocity_gap)."""
    pos, mat = head_camera_track(model, layout, dead_reckoned_qpos)
    return rw.velocity_gap(pos, mat, vio_linear_velocity, FPS)


def build_target(bag: str | Path, kinematic: str | Path | None = None) -> RecordingTarget:
    """PoseReg on the recording's flow, each frame placed on its VIO camera pose (as
    kinematic_node does: kinematic/infer.py, take_targets), the markers' object estimates,
    and the velocity gap of lambda_t."""
    model = load_model()
    layout = JointLayout.from_model(model)
    r = rec.read_recording(bag, images=True)
    if r.images is None or not len(r.images):
        raise rec.RecordingError(f"{bag}: the recording holds no camera images")
    if r.camera is None:
        raise rec.RecordingError(f"{bag}: the recording holds no camera info")
    idx = vio_at_images(r)
    vio_pos, vio_quat = r.vio_position[idx], r.vio_quat_wxyz[idx]
    estimator = KinematicEstimator.from_checkpoint(kinematic, layout)
    start = MeanPoseReference(model, layout, estimator).estimate(vio_pos[:1], vio_quat[:1])[0]
    dead_reckoned, states, phi = take_targets(estimator, flow_sequence(r.images), start,
                                              vio_pos, vio_quat, anchor="none")
    kin_qpos = place_on_cameras(layout, model, dead_reckoned, vio_pos, vio_quat)
    kin_local, _ = ground_truth_arrays(model, layout, kin_qpos)
    vio_v = r.vio_linear_velocity[idx]
    described = r.info.get("objects", [])
    K = np.asarray(r.camera["K"], float).reshape(3, 3)
    tracks = marker_tracks(described, r.images, K, vio_pos, vio_quat)
    return RecordingTarget(r.info.get("id", Path(bag).name), described, tracks, kin_qpos,
                           states[:, estimator.sl.joint_vel], phi.astype(np.float32),
                           kin_local, vio_pos, vio_quat, vio_v,
                           velocity_gap(model, layout, dead_reckoned, vio_v))


def target_from_reference(model, layout: JointLayout, ref, estimates: dict[str, np.ndarray],
                          vio_linear_velocity: np.ndarray,
                          dead_reckoned_qpos: np.ndarray) -> RecordingTarget:
    """The fine-tuning target of a data set's take from the arrays the benchmark scores it
    on (its TakeReference's sensor-derived parts only: the VIO-placed kinematic targets,
    phi, VIO, the marker estimates), so that the take is tuned on exactly those."""
    kin_local, _ = ground_truth_arrays(model, layout, ref.kin_qpos)
    vio_v = np.asarray(vio_linear_velocity, float)
    return RecordingTarget(ref.take_id, list(ref.objects), dict(estimates), ref.kin_qpos,
                           ref.kin_joint_vel, ref.phi, kin_local, ref.vio_position,
                           ref.vio_quat, vio_v,
                           velocity_gap(model, layout, dead_reckoned_qpos, vio_v))


LAMBDA_QUANTILES = (0.1, 0.25, 0.5, 0.75, 0.9)


def lambda_distribution(data_dir: str | Path, split: str = "train",
                        kinematic: str | Path | None = None,
                        scales: tuple[float, ...] = (SEED_LAMBDA_SCALE,)) -> dict:
    """The velocity gap of lambda_t over a split's frames, per action and overall: its
    quantiles ((m/s)^2), lambda_t's mean and quantiles at each of ``scales``, and the scale
    at which the median frame has lambda_t = 0.5 (k = ln 2 / median gap): the regressor
    trusted on half the frames. ``ego_pose finetune-lambda``."""
    model = load_model()
    layout = JointLayout.from_model(model)
    sel = None if split == "all" else split
    paths = take_paths(data_dir, sel)
    dead = reference_paths(data_dir, sel, kinematic, anchor="none")
    gaps: dict[str, list[np.ndarray]] = {}
    for path, ref_path in zip(paths, dead):
        ref = TakeReference.load(ref_path)
        vio_v = read_take(path, layout, images=False).vio_linear_velocity
        gaps.setdefault(ref.action, []).append(velocity_gap(model, layout, ref.kin_qpos,
                                                            vio_v))
    if not gaps:
        raise ValueError(f"{data_dir}: no takes in split {split!r}")
    groups = {a: np.concatenate(v) for a, v in sorted(gaps.items())}
    groups["overall"] = np.concatenate(list(groups.values()))

    def describe(g: np.ndarray) -> dict:
        row = {"frames": int(g.size),
               "gap_quantiles": dict(zip(map(str, LAMBDA_QUANTILES),
                                         np.quantile(g, LAMBDA_QUANTILES).tolist())),
               "lambda": {str(k): {"mean": float(np.exp(-k * g).mean()),
                                   "quantiles": dict(zip(map(str, LAMBDA_QUANTILES),
                                                         np.quantile(np.exp(-k * g),
                                                                     LAMBDA_QUANTILES).tolist()))}
                          for k in scales}}
        median = float(np.median(g))
        row["median_half_scale"] = float(np.log(2) / median) if median > 0 else None
        return row

    return {"split": split, "takes": len(paths), "scales": list(scales),
            "actions": {a: describe(g) for a, g in groups.items()}}


def format_lambda(result: dict) -> str:
    lines = [f"lambda_t's velocity gap |h_lv_hat - h_lv|^2 ((m/s)^2) over {result['takes']} "
             f"takes of split {result['split']}; lambda_t = exp(-k gap)",
             f"{'action':8s} {'frames':>7s} " + " ".join(f"{'gap p%d' % round(100 * q):>9s}"
                                                      for q in LAMBDA_QUANTILES)
             + " " + " ".join(f"{'mean l k=' + str(k):>12s}" for k in result["scales"])
             + f" {'k(median l=0.5)':>16s}"]
    for action, row in result["actions"].items():
        half = row["median_half_scale"]
        lines.append(f"{action:8s} {row['frames']:7d} " + " ".join(
            f"{v:9.3f}" for v in row["gap_quantiles"].values()) + " " + " ".join(
            f"{row['lambda'][str(k)]['mean']:12.3f}" for k in result["scales"])
            + f" {half if half is None else round(half, 3)!s:>16s}")
    return "\n".join(lines)
