"""Retargeting a CMU BVH clip onto the humanoid: a :class:`Motion` at 30 fps.

Steps: validate the clip (motion.validate); drop the added rest frame; keep the longest
continuous segment; express every body's rotation relative to its humanoid parent in the
humanoid's axes (BVH joints the humanoid drops are folded in); resample to the target rate
with spherical interpolation (scipy Slerp) of each rotation and linear interpolation of the
root position; decompose each rotation into the body's three hinge angles (continuous in
time); set the root height so that the lowest sole point touches the floor; differentiate
for qvel. Then measure: the humanoid's forward kinematics against the BVH's own joint
positions, joint-limit excess, and how flat the floor the feet stand on is.

Two skeletons are known (:class:`SkeletonMap`), told apart by their root joint's name:

- ``DAZ``, the CMU "Daz-friendly" conversion (``ego_pose_ros/data/cmu``), which the humanoid
  was built from: every body follows its BVH joint's rotation as it is, lengths are
  centimetres and the bone offsets are checked against the humanoid's.
- ``MOTIONBUILDER``, the CMU "MotionBuilder-friendly" conversion (``data/cmu_turns``): 31
  joints with other names, lengths in the ASF unit (1/0.45 inch), each subject's own bones.
  Its pose of zero rotations is not a standing pose (the legs splay 20 deg outwards, with
  the feet rolled to match); its T-pose is frame 0, which straightens the legs, lowers the
  arms by 8 deg and bends the neck. Rotations are taken relative to that frame; a limb
  body's world rotation is then the source joint's times the rotation that takes the
  humanoid's rest bone direction onto the source's bone in the T-pose (the humanoid's
  forearms and hands point 17-22 deg forwards, the subject's straight out), so that the
  humanoid's bones point where the captured bones point. The source is scaled by the
  humanoid's leg length over the subject's, and the root is placed so that the humanoid's
  hip joints sit on the captured ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

import mujoco
import numpy as np
import yaml
from scipy.spatial.transform import Rotation, Slerp

from ego_pose_ros.bvh import BvhClip, read_bvh
from ego_pose_ros.humanoid import spec
from ego_pose_ros.humanoid.kinematics import finite_difference_qvel, forward_kinematics
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model, reference_skeleton
from ego_pose_ros.motion import floor, validate
from ego_pose_ros.motion.motion import Defect, Motion
from ego_pose_ros.motion.posture import posture
from ego_pose_ros.motion.skeletons import DAZ, SkeletonMap, skeleton_map, source_bodies


@dataclass(frozen=True)
class RetargetConfig:
    """Retargeting parameters; ``config/retarget.yaml`` holds the defaults."""

    fps: float = 30.0
    """Frame rate of the Motion produced (Hz)."""
    ground_percentile: float = 2.0
    """The percentile of per-frame lowest sole height that is put on the floor (a robust
    minimum: a glitch frame or two may penetrate rather than lift the whole take)."""
    level_floor: bool = True
    """Rotate a clip whose floor climbs along the walk so that it is level."""
    floor_tilt_report: float = 0.005
    """A floor slope (m per m walked) below which the clip is left as it is."""
    uneven_floor_m: float = 0.05
    """Stance height varying more than this over a take is reported as an uneven floor."""
    max_root_speed_m_s: float = validate.MAX_ROOT_SPEED_M_S
    """Faster root motion between two frames is a capture glitch: the clip is split there."""
    max_joint_speed_deg_s: float = validate.MAX_JOINT_SPEED_DEG_S
    """Faster joint rotation between two frames is a glitch: the clip is split there."""

    @classmethod
    def from_yaml(cls, path: str | Path) -> "RetargetConfig":
        try:
            raw = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise ValueError(f"{path}: cannot read the retargeting config: {exc}") from exc
        if not isinstance(raw, dict):
            raise ValueError(f"{path}: expected a mapping of parameters, found "
                             f"{type(raw).__name__}")
        known = {f.name: f.type for f in fields(cls)}
        unknown = sorted(set(raw) - set(known))
        if unknown:
            raise ValueError(f"{path}: unknown parameters {unknown}; expected some of "
                             f"{sorted(known)}")
        values = {}
        for key, value in raw.items():
            default = getattr(cls(), key)
            if isinstance(default, bool):
                ok = isinstance(value, bool)
            else:
                ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not ok:
                raise ValueError(f"{path}: {key} must be a {type(default).__name__}, "
                                 f"found {value!r}")
            values[key] = type(default)(value)
        return cls(**values)


@dataclass
class RetargetResult:
    """The retargeted motion and what was measured on the way."""

    motion: Motion
    fk_error_cm: float  # mean over retained joints and frames
    fk_error_max_cm: float
    fk_error_per_joint_cm: dict[str, float]
    ground_offset_m: float  # what was added to the root height
    beyond_limits_deg: dict[str, float] = field(default_factory=dict)  # joint -> worst excess
    source_fps: float = 0.0
    source_frames_kept: tuple[int, int] = (0, 0)
    skeleton: str = DAZ.name  # the SkeletonMap used
    scale: float = 1.0  # humanoid length per source length (the root path is scaled by it)
    rest_correction_deg: dict[str, float] = field(default_factory=dict)  # body -> angle
    posture: dict[str, float] = field(default_factory=dict)  # motion.posture's means

    def report(self) -> dict:
        """What ``ego_pose inspect-motion --json`` prints."""
        m = self.motion
        return {
            "file": Path(m.source).name, "frames": m.num_frames, "fps": m.fps,
            "duration_s": round(m.duration_s, 4), "subject": m.subject,
            "source_fps": self.source_fps, "source_frames_kept": list(self.source_frames_kept),
            "defects": [d.to_dict() for d in m.defects],
            "fk_error_cm": round(self.fk_error_cm, 6),
            "fk_error_max_cm": round(self.fk_error_max_cm, 6),
            "fk_error_per_joint_cm": {k: round(v, 6) for k, v in
                                      self.fk_error_per_joint_cm.items()},
            "ground_offset_m": round(self.ground_offset_m, 4),
            "beyond_limits_deg": {k: round(v, 2) for k, v in self.beyond_limits_deg.items()},
            "skeleton": self.skeleton, "scale": round(self.scale, 4),
            "rest_correction_deg": {k: round(v, 2) for k, v in
                                    self.rest_correction_deg.items()},
            "posture": {k: round(v, 2) for k, v in self.posture.items()},
        }


def _continuous_quat(q_xyzw: np.ndarray) -> np.ndarray:
    """MuJoCo (w, x, y, z) quaternions with the sign chosen continuous in time."""
    q = np.concatenate([q_xyzw[:, 3:], q_xyzw[:, :3]], axis=1)
    for t in range(1, len(q)):
        if np.dot(q[t], q[t - 1]) < 0.0:
            q[t] = -q[t]
    return q


def _skeleton_defects(clip: BvhClip, skeleton: SkeletonMap) -> list[Defect]:
    """The skeleton against the reference (or, for a map without one, the joints the map
    needs); ValueError for a skeleton that lacks a joint."""
    kept_joints = [skeleton.joints[b.name] for b in spec.BODIES]
    if skeleton.reference:
        defects = validate.skeleton_mismatch(
            clip.skeleton, reference_skeleton(),
            kept_joints + [j for b in spec.BODIES for j in b.bvh_parent_chain],
            skeleton.units_to_m)
    else:
        defects = validate.missing_joints(clip.skeleton, skeleton.required_joints())
    if any(d.kind == "missing_joint" for d in defects):
        missing = [d.detail for d in defects if d.kind == "missing_joint"]
        raise ValueError(f"{clip.path}: not a CMU-layout skeleton: {'; '.join(missing)}")
    return defects


def _first_motion_frame(clip: BvhClip, skeleton: SkeletonMap) -> tuple[int, Defect]:
    """1 where frame 0 is the added T-pose (dropped), else 0; ValueError where the skeleton's
    rest pose is that T-pose and frame 0 is not one."""
    if clip.num_frames > 1 and validate.is_rest_frame(clip, list(skeleton.rest_joints), 0):
        return 1, Defect("rest_frame", (0,), "frame 0 is the added T-pose", "dropped")
    if skeleton.tpose_rest:
        joints = ", ".join(skeleton.rest_joints)
        raise ValueError(f"{clip.path}: frame 0 is not a T-pose ({joints} not all at "
                         f"zero), and the {skeleton.name} skeleton's rest pose is its "
                         "T-pose frame")
    return 0, Defect("no_rest_frame", (), "frame 0 is not a T-pose",
                     "kept: every frame is treated as motion")


def _longest_segment(clip: BvhClip, skeleton: SkeletonMap, config: RetargetConfig,
                     first: int) -> tuple[int, int, list[Defect]]:
    """The longest stretch [start, end) without a root or pose jump, and the jumps and flips
    found, as defects."""
    kept_joints = [skeleton.joints[b.name] for b in spec.BODIES]
    # Jumps out of a dropped rest frame belong to it, not to the motion.
    jumps = [d for d in validate.root_jumps(clip, skeleton.units_to_m, config.max_root_speed_m_s)
             if d.frames[0] >= first]
    pose_jumps, flips = validate.pose_jumps_and_flips(clip, kept_joints[1:],
                                                     config.max_joint_speed_deg_s)
    pose_jumps = [d for d in pose_jumps if d.frames[0] >= first]
    pose_jumps = validate.merge_pose_jumps(validate.label_blend_from_rest(
        pose_jumps, first, clip.fps, config.max_joint_speed_deg_s))
    segments = validate.continuous_segments(clip.num_frames, first, jumps + pose_jumps, clip.fps)
    if not segments:
        raise ValueError(f"{clip.path}: no continuous segment of at least "
                         f"{validate.MIN_SEGMENT_S} s between the defects found: "
                         + "; ".join(d.detail for d in jumps + pose_jumps))
    start, end = max(segments, key=lambda s: s[1] - s[0])
    kept = f"kept frames {start}..{end - 1}, the longest continuous segment"
    defects = [Defect(d.kind, d.frames, d.detail, f"split there; {kept}")
               for d in jumps + pose_jumps]
    return start, end, defects + flips


def _resampled_angles(rot: np.ndarray, src_t: np.ndarray, dst_t: np.ndarray,
                      num_joints: int) -> np.ndarray:
    """(T, J) each body's rotation relative to its parent, Slerp-resampled at ``dst_t`` and
    written as its hinge angles (unwrapped over time)."""
    angles = np.zeros((len(dst_t), num_joints))
    column = 0
    position = {b.name: i for i, b in enumerate(spec.BODIES)}
    for i, body in enumerate(spec.BODIES[1:], start=1):
        local = np.swapaxes(rot[:, position[body.parent]], 1, 2) @ rot[:, i]
        local_rot = Slerp(src_t, Rotation.from_matrix(local))(dst_t)
        euler = np.unwrap(local_rot.as_euler(body.hinge_order.upper()), axis=0)
        angles[:, column:column + 3] = euler
        column += 3
    return angles


def retarget_clip(clip: BvhClip, model: mujoco.MjModel | None = None,
                  config: RetargetConfig = RetargetConfig(),
                  skeleton: SkeletonMap | None = None) -> RetargetResult:
    """Retarget a parsed clip; ``skeleton`` (default: chosen by :func:`skeleton_map`) says
    how its joints drive the humanoid."""
    fps = config.fps
    model = load_model() if model is None else model
    skeleton = skeleton_map(clip) if skeleton is None else skeleton
    layout = JointLayout.from_model(model)
    name = clip.path.stem
    defects = _skeleton_defects(clip, skeleton)
    first, rest = _first_motion_frame(clip, skeleton)
    defects.append(rest)
    start, end, found = _longest_segment(clip, skeleton, config, first)
    defects += found

    src = source_bodies(clip, skeleton, model)
    rot, src_root, src_joints = (src.rot[start:end], src.root_pos[start:end],
                                 src.joint_pos[start:end])
    src_t = np.arange(end - start) / clip.fps
    dst_t = np.arange(0.0, src_t[-1] + 1e-9, 1.0 / fps)
    source_frames = start + dst_t * clip.fps

    # Root: linear position, Slerp rotation.
    root_pos = np.stack([np.interp(dst_t, src_t, src_root[:, k]) for k in range(3)], axis=1)
    root_rot = Slerp(src_t, Rotation.from_matrix(rot[:, 0]))(dst_t)
    root_quat = _continuous_quat(root_rot.as_quat())
    angles = _resampled_angles(rot, src_t, dst_t, layout.num_joints)

    qpos = layout.compose_qpos(root_pos, root_quat, angles)
    sole_z = forward_kinematics(model, qpos).site_pos[:, layout.foot_site_ids, 2].min(axis=1)
    tilt, tilt_defect = floor.floor_tilt(root_pos, sole_z, fps, config.floor_tilt_report)
    if tilt_defect is not None and config.level_floor:
        defects.append(tilt_defect)
        root_pos = tilt.apply(root_pos)
        root_quat = _continuous_quat((tilt * root_rot).as_quat())
        qpos = layout.compose_qpos(root_pos, root_quat, angles)
    poses = forward_kinematics(model, qpos)
    sole_z = poses.site_pos[:, layout.foot_site_ids, 2].min(axis=1)
    ground = float(np.percentile(sole_z, config.ground_percentile))
    qpos[:, layout.root_qpos + 2] -= ground
    sole_z -= ground
    defects += floor.floor_defects(sole_z, fps, source_frames, config.uneven_floor_m)
    defects += floor.backtracking(qpos[:, layout.root_qpos:layout.root_qpos + 2], fps,
                             source_frames, root_quat)

    # FK error: humanoid body origins against the BVH joint centres at the same times.
    bvh_pos = np.stack([np.stack([np.interp(dst_t, src_t, src_joints[:, i, k])
                                  for k in range(3)], axis=1) for i in range(len(spec.BODIES))],
                       axis=1)
    bvh_pos = tilt.apply(bvh_pos.reshape(-1, 3)).reshape(bvh_pos.shape)
    bvh_pos[..., 2] -= ground
    model_pos = poses.body_pos[:, layout.body_ids].copy()
    model_pos[..., 2] -= ground
    err = np.linalg.norm(model_pos - bvh_pos, axis=2)  # (T, bodies)
    per_joint = {b.name: float(err[:, i].mean() * 100) for i, b in enumerate(spec.BODIES)}

    beyond = floor.limit_excess(layout, angles)
    if beyond:
        worst = ", ".join(f"{k} {v:.0f}" for k, v in sorted(beyond.items(), key=lambda kv: -kv[1]))
        defects.append(Defect("beyond_joint_limit", (),
                              f"angles beyond the humanoid's human limits (worst excess, deg): "
                              f"{worst}", "kept: the simulation enforces the limits"))

    qvel = finite_difference_qvel(model, qpos, 1.0 / fps)
    subject = name.split("_")[0] if "_" in name else ""
    motion = Motion(name, qpos, qvel, fps, str(clip.path), subject, source_frames, defects)
    return RetargetResult(motion, float(err.mean() * 100), float(err.max() * 100), per_joint,
                          -ground, beyond, clip.fps, (start, end - 1), skeleton.name,
                          src.scale, src.rest_correction_deg, posture(model, qpos))


def load_motion(path: str | Path, model: mujoco.MjModel | None = None,
                config: RetargetConfig = RetargetConfig()) -> RetargetResult:
    """Read, validate and retarget a BVH file."""
    return retarget_clip(read_bvh(path), model, config)


def format_report(r: dict) -> str:
    """A clip's :meth:`RetargetResult.report` as `ego_pose inspect-motion` prints it."""
    lines = [
        f"{r['file']}: {r['frames']} frames at {r['fps']:g} fps ({r['duration_s']:.2f} s), "
        f"source {r['source_fps']:g} fps, frames {r['source_frames_kept'][0]}.."
        f"{r['source_frames_kept'][1]} kept",
        f"  FK error vs the BVH joints: mean {r['fk_error_cm']:.4f} cm, "
        f"max {r['fk_error_max_cm']:.4f} cm; root raised {r['ground_offset_m']:+.3f} m "
        "to put the lowest sole on the floor",
        f"  defects: {len(r['defects'])}",
    ]
    if r.get("posture"):
        lines.insert(2, f"  posture: pelvis pitched {r['posture']['pelvis_pitch_deg']:+.1f} deg "
                        f"forward, head turned {r['posture']['head_pelvis_yaw_deg']:+.1f} deg "
                        "from the pelvis (means)")
    for d in r["defects"]:
        frames = f" {d['frames']}" if d["frames"] else ""
        lines.append(f"    - {d['kind']}{frames}: {d['detail']} -> {d['action']}")
    return "\n".join(lines)
