"""Reading a generated data set back as arrays, one take at a time.

``iter_takes(data_dir, split="train")`` yields :class:`TakeData` for the takes of a split
without holding more than one take in memory (a take's camera frames stream with
``recording.iter_images``). Ground-truth qpos is rebuilt in the humanoid's layout from /gt/root and
/gt/joint_states (by joint name, so a recording's joint order does not matter).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ego_pose_ros import recording as rec
from ego_pose_ros.humanoid.layout import JointLayout

SPLIT_KEYS = {"split", "cross_subject_split"}


@dataclass
class TakeData:
    """One take as arrays (T frames at the image stamps)."""

    take_id: str
    action: str
    info: dict
    stamps_ns: np.ndarray  # (T,)
    images: np.ndarray | None  # (T, H, W, 3) uint8, or None when not loaded
    camera: dict | None  # K, width, height
    vio_position: np.ndarray  # (T, 3)
    vio_quat_wxyz: np.ndarray  # (T, 4)
    vio_linear_velocity: np.ndarray  # (T, 3), camera frame
    vio_angular_velocity: np.ndarray  # (T, 3), camera frame
    qpos: np.ndarray  # (T, nq) ground truth, humanoid layout
    qvel_joints: np.ndarray  # (T, J) ground-truth hinge velocities, humanoid order
    head_position: np.ndarray  # (T, 3) true head camera
    head_quat_wxyz: np.ndarray  # (T, 4)
    objects: dict[str, dict]  # name -> position (T, 3), quat_wxyz (T, 4)
    synthetic: np.ndarray  # (T,) bool

    @property
    def num_frames(self) -> int:
        return len(self.stamps_ns)


def load_manifest(data_dir: str | Path) -> dict:
    path = Path(data_dir) / "manifest.json"
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise rec.RecordingError(f"{path}: no manifest: expected a data set made by "
                                 "`ego_pose generate`") from None
    except json.JSONDecodeError as exc:
        raise rec.RecordingError(f"{path}: not valid JSON: {exc}") from exc


def vio_at_images(r: rec.Recording) -> np.ndarray:
    """Index of the VIO message at each image's stamp (a RecordingError if one lacks it)."""
    if not len(r.vio_stamps_ns):
        raise rec.RecordingError(f"{r.path}: the recording holds no VIO odometry")
    vio_idx = np.searchsorted(r.vio_stamps_ns, r.image_stamps_ns)
    vio_ok = (vio_idx < len(r.vio_stamps_ns)) & (
        r.vio_stamps_ns[np.minimum(vio_idx, len(r.vio_stamps_ns) - 1)] == r.image_stamps_ns)
    if not vio_ok.all():
        raise rec.RecordingError(f"{r.path}: {int((~vio_ok).sum())} images have no VIO "
                                 "message at their stamp")
    return vio_idx


def read_take(path: str | Path, layout: JointLayout, images: bool = True) -> TakeData:
    r = rec.read_recording(path, images=images)
    T = len(r.image_stamps_ns)
    if T == 0:
        raise rec.RecordingError(f"{path}: the recording holds no camera images")
    if not np.array_equal(r.gt_stamps_ns, r.image_stamps_ns):
        raise rec.RecordingError(f"{path}: ground-truth stamps differ from the image stamps; "
                                 "expected one ground-truth message per image, same stamp")
    order = [r.joint_names.index(n) if n in r.joint_names else -1 for n in layout.joint_names]
    if min(order) < 0:
        missing = [n for n, i in zip(layout.joint_names, order) if i < 0]
        raise rec.RecordingError(f"{path}: /gt/joint_states lacks joints {missing[:5]}...")
    qpos = layout.compose_qpos(r.gt_root_position, r.gt_root_quat_wxyz,
                               r.gt_joint_position[:, order])
    vio_idx = vio_at_images(r)
    synthetic = np.zeros(T, bool)
    for first, last in r.info.get("synthetic_ranges", []):
        synthetic[first:last + 1] = True
    objects = {n: {"position": o["position"], "quat_wxyz": o["quat_wxyz"]}
               for n, o in r.objects.items()}
    return TakeData(r.info.get("id", Path(path).name), r.info.get("action", ""), r.info,
                    r.image_stamps_ns, r.images, r.camera, r.vio_position[vio_idx],
                    r.vio_quat_wxyz[vio_idx], r.vio_linear_velocity[vio_idx],
                    r.vio_angular_velocity[vio_idx], qpos, r.gt_joint_velocity[:, order],
                    r.gt_head_position, r.gt_head_quat_wxyz, objects, synthetic)


def check_split_key(split_key: str) -> str:
    """``split_key`` if it names one of the manifest's splits, else a ValueError."""
    if split_key not in SPLIT_KEYS:
        raise ValueError(f"split_key must be one of {sorted(SPLIT_KEYS)}, found {split_key!r}")
    return split_key


def take_paths(data_dir: str | Path, split: str | None = None,
               split_key: str = "split") -> list[Path]:
    """Recordings of a split ("train", "test", or None for all), in take order."""
    check_split_key(split_key)
    manifest = load_manifest(data_dir)
    out = []
    for take in manifest["takes"]:
        if "bytes" not in take:
            continue  # still pending
        if split is None or take[split_key] == split:
            out.append(Path(data_dir) / take["path"])
    return out


def iter_takes(data_dir: str | Path, layout: JointLayout, split: str | None = "train",
               split_key: str = "split", images: bool = True) -> Iterator[TakeData]:
    for path in take_paths(data_dir, split, split_key):
        yield read_take(path, layout, images=images)
