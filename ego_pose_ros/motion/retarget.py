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
from scipy.ndimage import minimum_filter1d
from scipy.spatial.transform import Rotation, Slerp

from ego_pose_ros.humanoid import spec
from ego_pose_ros.humanoid.kinematics import finite_difference_qvel, forward_kinematics
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model, reference_skeleton
from ego_pose_ros.motion import validate
from ego_pose_ros.motion.bvh import BvhClip, read_bvh
from ego_pose_ros.motion.motion import Defect, Motion

STANCE_WINDOW_S = 1.0  # a walking foot lands at least once a second
PENETRATION_REPORT_M = 0.01
FLOOR_FIT_MIN_EXTENT_M = 1.0  # fit the floor only over a walk of at least this length
BACKTRACK_SPEED_M_S = 0.2
BACKTRACK_MAX_FRACTION = 0.05
TURNING_WALK_DEG = 45.0  # a walk whose heading turns more than this has no one direction
ARM_JOINTS = ["rShldr", "lShldr", "rForeArm", "lForeArm"]  # straight out in the T-pose
ASF_UNIT_M = 0.0254 / 0.45  # the CMU ASF length unit: 1/0.45 inch


@dataclass(frozen=True)
class SkeletonMap:
    """How one family of BVH skeletons drives the humanoid's bodies.

    joints: humanoid body name -> the source joint whose world rotation the body follows
        (source joints between two mapped ones are folded into the child body).
    bones: humanoid body name -> (source point, reference point) at the far end of the bone
        whose rest direction is matched, a point being a joint name or ``"joint/end"`` for
        its End Site; the reference point is on the skeleton the humanoid was built from
        (model.reference_skeleton). The body's world rotation is the source joint's times
        the smallest rotation taking the humanoid's rest bone direction onto the source's.
        Bodies not listed take the source joint's world rotation as it is: both rest poses
        stand upright and face forward, and their trunk, head and collar bones differ by
        the figures' build, not by posture.
    units_to_m: metres per source length unit.
    rest_joints: joints whose rotation channels are all within REST_POSE_MAX_DEG of zero in
        the added T-pose frame 0 (and never all together in motion).
    hips: source joints at the (left, right) hip joint centres, or None. Given, the source
        is scaled by the humanoid's leg length (hip to ankle) over its own, and the root is
        placed so that the midpoint of the humanoid's hip joints lies on the source's; None,
        the root follows the source root joint and lengths are only converted to metres
        (the reference skeleton, whose bones are the humanoid's).
    reference: the source has the bones of the skeleton the humanoid was built from: they
        are checked and any difference is reported.
    tpose_rest: the source's rest pose is its added T-pose frame 0, not the pose of zero
        rotations: rotations are taken relative to frame 0's and bones as they lie there
        (the humanoid's rest pose is a T-pose with the feet flat).
    """

    name: str
    root: str  # the source's root joint name, which tells the skeleton family apart
    joints: dict[str, str]
    units_to_m: float
    rest_joints: tuple[str, ...]
    bones: dict[str, tuple[str, str]] = field(default_factory=dict)
    hips: tuple[str, str] | None = None
    reference: bool = False
    tpose_rest: bool = False

    def required_joints(self) -> list[str]:
        """Every source joint the map reads, in BODIES order, then the bones' far ends."""
        out = [self.joints[b.name] for b in spec.BODIES]
        out += [p.partition("/")[0] for p, _ in self.bones.values()]
        out += list(self.hips or ()) + list(self.rest_joints)
        return list(dict.fromkeys(out))


DAZ = SkeletonMap("cmu_daz", "hip", {b.name: b.bvh for b in spec.BODIES}, spec.BVH_UNITS_TO_M,
                  tuple(ARM_JOINTS), reference=True)


def _motionbuilder_map() -> SkeletonMap:
    joints = {"pelvis": "Hips", "abdomen": "LowerBack", "chest": "Spine1", "neck": "Neck1",
              "head": "Head"}
    bones = {}
    for s, side in (("l", "Left"), ("r", "Right")):
        joints.update({
            f"{s}_collar": f"{side}Shoulder", f"{s}_upper_arm": f"{side}Arm",
            f"{s}_forearm": f"{side}ForeArm", f"{s}_hand": f"{side}Hand",
            f"{s}_thigh": f"{side}UpLeg", f"{s}_shin": f"{side}Leg", f"{s}_foot": f"{side}Foot"})
        bones.update({
            f"{s}_upper_arm": (f"{side}ForeArm", f"{s}ForeArm"),
            f"{s}_forearm": (f"{side}Hand", f"{s}Hand"),
            f"{s}_hand": (f"{side}HandIndex1", f"{s}Mid1"),
            f"{s}_thigh": (f"{side}Leg", f"{s}Shin"),
            f"{s}_shin": (f"{side}Foot", f"{s}Foot"),
            f"{s}_foot": (f"{side}ToeBase", f"{s}Foot/end"),  # ankle to the ball of the foot
        })
    # The T-pose frame rotates the legs and the upper arms out of the zero pose (it straightens
    # the splayed legs): the forearms and hands are what it holds at zero.
    rest = ("LeftForeArm", "RightForeArm", "LeftHand", "RightHand")
    return SkeletonMap("cmu_motionbuilder", "Hips", joints, ASF_UNIT_M, rest, bones,
                       hips=("LeftUpLeg", "RightUpLeg"), tpose_rest=True)


MOTIONBUILDER = _motionbuilder_map()
SKELETONS = (DAZ, MOTIONBUILDER)


def skeleton_map(clip: BvhClip) -> SkeletonMap:
    """The map for a clip's skeleton, chosen by its root joint's name (``hip``: Daz,
    ``Hips``: MotionBuilder); an unknown root gets the Daz map, whose joint check then says
    what is missing."""
    root = clip.skeleton.joints[0].name
    return next((m for m in SKELETONS if m.root == root), DAZ)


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
        import yaml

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
        }


def _bvh_globals(clip: BvhClip, units_to_m: float = spec.BVH_UNITS_TO_M
                 ) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (T, J, 3, 3) and positions (T, J, 3, metres) of every BVH joint, in
    the world's axes (z up)."""
    rot, pos = clip.global_transforms()
    C = spec.BVH_TO_WORLD
    # Body frames align with the world in the rest pose, as BVH frames do: conjugate.
    rot_world = C @ rot @ C.T
    pos_world = np.einsum("ij,tkj->tki", C, pos) * units_to_m
    return rot_world, pos_world


def _shortest_arc(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3x3) that turns direction a onto direction b."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    axis = np.cross(a, b)
    angle = np.arctan2(np.linalg.norm(axis), float(a @ b))
    if np.linalg.norm(axis) < 1e-12:
        return np.eye(3)  # (never antiparallel here: the bones point the same general way)
    return Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()


@dataclass
class SourceBodies:
    """The source clip seen as the humanoid's bodies, at the source's frame rate, world axes.

    rot: (T, B, 3, 3) world rotation each body takes (spec.BODIES order).
    root_pos: (T, 3) the humanoid root's position (m).
    joint_pos: (T, B, 3) where the source puts each body's origin (its joint's centre; the
        root's position for the pelvis when the root is placed from the hips), scaled as the
        root is: what the humanoid's forward kinematics is measured against.
    rest_correction_deg: body -> angle of its rest-pose correction.
    scale: humanoid length per source length (1 for the reference skeleton).
    """

    rot: np.ndarray
    root_pos: np.ndarray
    joint_pos: np.ndarray
    rest_correction_deg: dict[str, float]
    scale: float


def _humanoid_rest(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Body origins (world, m) of the humanoid in its rest pose, root at the origin."""
    layout = JointLayout.from_model(model)
    q = layout.compose_qpos(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]),
                            np.zeros(layout.num_joints))
    pos = forward_kinematics(model, q).body_pos[0]
    return {b.name: pos[i] for b, i in zip(spec.BODIES, layout.body_ids)}


def source_bodies(clip: BvhClip, skeleton: SkeletonMap, model: mujoco.MjModel) -> SourceBodies:
    """Every humanoid body's world rotation and the root position, frame by frame, from the
    clip's joints through ``skeleton`` (see :class:`SkeletonMap`)."""
    rot, pos = _bvh_globals(clip, skeleton.units_to_m)
    index = {j.name: i for i, j in enumerate(clip.skeleton.joints)}
    if skeleton.tpose_rest:
        # Rotations from the T-pose, and bones as they lie in it (world axes, metres).
        rot = rot @ np.swapaxes(rot[:1], 2, 3)
        src_bone = lambda joint, end: pos[0, index[end]] - pos[0, index[joint]]  # noqa: E731
    else:
        C = spec.BVH_TO_WORLD * skeleton.units_to_m
        src_bone = lambda joint, end: C @ (clip.skeleton.rest_point(end)  # noqa: E731
                                           - clip.skeleton.rest_point(joint))
    reference = reference_skeleton()
    body_rot = np.empty((clip.num_frames, len(spec.BODIES), 3, 3))
    corrections = {}
    for i, body in enumerate(spec.BODIES):
        joint = skeleton.joints[body.name]
        body_rot[:, i] = rot[:, index[joint]]
        if body.name in skeleton.bones:
            src_end, ref_end = skeleton.bones[body.name]
            ref_bone = spec.BVH_TO_WORLD @ (reference.rest_point(ref_end)
                                            - reference.rest_point(body.bvh))
            fix = _shortest_arc(ref_bone, src_bone(joint, src_end))
            body_rot[:, i] = body_rot[:, i] @ fix
            corrections[body.name] = float(np.degrees(Rotation.from_matrix(fix).magnitude()))
    joint_pos = pos[:, [index[skeleton.joints[b.name]] for b in spec.BODIES]]
    if skeleton.hips is None:
        return SourceBodies(body_rot, pos[:, index[skeleton.joints["pelvis"]]], joint_pos,
                            corrections, 1.0)
    rest = _humanoid_rest(model)
    legs = []
    for s, hip in zip("lr", skeleton.hips):
        knee, ankle = skeleton.joints[f"{s}_shin"], skeleton.joints[f"{s}_foot"]
        source = (np.linalg.norm(src_bone(hip, knee)) + np.linalg.norm(src_bone(knee, ankle)))
        humanoid = (np.linalg.norm(rest[f"{s}_shin"] - rest[f"{s}_thigh"])
                    + np.linalg.norm(rest[f"{s}_foot"] - rest[f"{s}_shin"]))
        legs.append(humanoid / source)
    scale = float(np.mean(legs))
    hip_mid = scale * pos[:, [index[h] for h in skeleton.hips]].mean(axis=1)
    offset = 0.5 * (rest["l_thigh"] + rest["r_thigh"]) - rest["pelvis"]
    root_pos = hip_mid - body_rot[:, 0] @ offset
    joint_pos = scale * joint_pos
    joint_pos[:, 0] = root_pos
    return SourceBodies(body_rot, root_pos, joint_pos, corrections, scale)


def _continuous_quat(q_xyzw: np.ndarray) -> np.ndarray:
    """MuJoCo (w, x, y, z) quaternions with the sign chosen continuous in time."""
    q = np.concatenate([q_xyzw[:, 3:], q_xyzw[:, :3]], axis=1)
    for t in range(1, len(q)):
        if np.dot(q[t], q[t - 1]) < 0.0:
            q[t] = -q[t]
    return q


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
    defects: list[Defect] = []
    units = skeleton.units_to_m
    kept_joints = [skeleton.joints[b.name] for b in spec.BODIES]

    if skeleton.reference:
        defects += validate.skeleton_mismatch(
            clip.skeleton, reference_skeleton(),
            kept_joints + [j for b in spec.BODIES for j in b.bvh_parent_chain], units)
    else:
        defects += validate.missing_joints(clip.skeleton, skeleton.required_joints())
    if any(d.kind == "missing_joint" for d in defects):
        missing = [d.detail for d in defects if d.kind == "missing_joint"]
        raise ValueError(f"{clip.path}: not a CMU-layout skeleton: {'; '.join(missing)}")

    first = 0
    if clip.num_frames > 1 and validate.is_rest_frame(clip, list(skeleton.rest_joints), 0):
        first = 1
        defects.append(Defect("rest_frame", (0,), "frame 0 is the added T-pose",
                              "dropped"))
    else:
        if skeleton.tpose_rest:
            joints = ", ".join(skeleton.rest_joints)
            raise ValueError(f"{clip.path}: frame 0 is not a T-pose ({joints} not all at "
                             f"zero), and the {skeleton.name} skeleton's rest pose is its "
                             "T-pose frame")
        defects.append(Defect("no_rest_frame", (), "frame 0 is not a T-pose",
                              "kept: every frame is treated as motion"))

    # Jumps out of a dropped rest frame belong to it, not to the motion.
    jumps = [d for d in validate.root_jumps(clip, units, config.max_root_speed_m_s)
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
    for d in jumps + pose_jumps:
        defects.append(Defect(d.kind, d.frames, d.detail, f"split there; {kept}"))
    defects += flips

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

    angles = np.zeros((len(dst_t), layout.num_joints))
    column = 0
    position = {b.name: i for i, b in enumerate(spec.BODIES)}
    for i, body in enumerate(spec.BODIES[1:], start=1):
        local = np.swapaxes(rot[:, position[body.parent]], 1, 2) @ rot[:, i]
        local_rot = Slerp(src_t, Rotation.from_matrix(local))(dst_t)
        euler = np.unwrap(local_rot.as_euler(body.hinge_order.upper()), axis=0)
        angles[:, column:column + 3] = euler
        column += 3

    qpos = layout.compose_qpos(root_pos, root_quat, angles)
    sole_z = forward_kinematics(model, qpos).site_pos[:, layout.foot_site_ids, 2].min(axis=1)
    tilt, tilt_defect = _floor_tilt(root_pos, sole_z, fps, config.floor_tilt_report)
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
    defects += _floor_defects(sole_z, fps, source_frames, config.uneven_floor_m)
    defects += _backtracking(qpos[:, layout.root_qpos:layout.root_qpos + 2], fps,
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

    beyond = _limit_excess(layout, angles)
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
                          src.scale, src.rest_correction_deg)


def _stance_height(sole_z: np.ndarray, fps: float) -> np.ndarray:
    """Per frame, the lowest sole point within STANCE_WINDOW_S around it: the floor height
    under a walking person (one foot is always down within a second)."""
    window = max(1, int(round(STANCE_WINDOW_S * fps)))
    return minimum_filter1d(sole_z, size=window, mode="nearest")


def _floor_tilt(root_pos: np.ndarray, sole_z: np.ndarray, fps: float,
                report_slope: float) -> tuple[Rotation, Defect | None]:
    """Fit a plane to the stance height against the root's horizontal position. A capture
    whose vertical axis was off makes a straight walk climb or descend steadily; the
    rotation returned levels it (identity where the slope is under ``report_slope``)."""
    xy = root_pos[:, :2] - root_pos[:, :2].mean(axis=0)
    # Only the slope along the walk is observable from a straight walk: fit that one.
    _, _, vt = np.linalg.svd(xy, full_matrices=False)
    direction = vt[0]
    along = xy @ direction
    if np.ptp(along) < FLOOR_FIT_MIN_EXTENT_M:
        return Rotation.identity(), None
    stance = _stance_height(sole_z, fps)
    slope, _ = np.polyfit(along, stance, 1)
    if abs(slope) < report_slope:
        return Rotation.identity(), None
    # Rotate about the horizontal axis across the walk by the angle that levels the slope.
    angle = float(np.arctan(slope))
    axis = np.array([-direction[1], direction[0], 0.0])
    tilt = Rotation.from_rotvec(axis * angle)
    if tilt.apply(np.append(direction, slope))[2] > abs(slope) * 1e-6:
        tilt = tilt.inv()
    slope = abs(slope)
    defect = Defect("tilted_floor", (),
                    f"the feet's contact height climbs {slope * 100:.1f} cm per metre walked, "
                    f"a {np.degrees(abs(angle)):.2f} deg tilt along the walk (the capture's "
                    "vertical axis was off, or the floor slopes)",
                    "levelled: the clip is rotated so that the floor it walks on is horizontal")
    return tilt, defect


def _floor_defects(sole_z: np.ndarray, fps: float, source_frames: np.ndarray,
                   uneven_m: float) -> list[Defect]:
    out = []
    if len(sole_z) >= STANCE_WINDOW_S * fps:
        stance = _stance_height(sole_z, fps)
        spread = float(stance.max() - stance.min())
        if spread > uneven_m:
            out.append(Defect(
                "uneven_floor", (),
                f"the lowest foot's contact height changes by {spread * 100:.1f} cm over the "
                f"take (limit {uneven_m * 100:.0f} cm): the capture floor was not flat",
                "kept; the root height is set from the lowest contacts, so on a flat floor "
                "some steps float or penetrate"))
    deep = sole_z < -PENETRATION_REPORT_M
    if deep.any():
        where = np.flatnonzero(deep)
        out.append(Defect(
            "floor_penetration", (int(source_frames[where[0]]), int(source_frames[where[-1]])),
            f"{where.size} of {len(sole_z)} frames put a sole more than "
            f"{PENETRATION_REPORT_M * 100:.0f} cm below the floor (deepest "
            f"{-sole_z.min() * 100:.1f} cm)", "kept"))
    return out


def _backtracking(root_xy: np.ndarray, fps: float, source_frames: np.ndarray,
                  root_quat: np.ndarray | None = None) -> list[Defect]:
    """A walk's pelvis never moves backwards; a clip where it does often is not a clean walk
    (07_12 surges forward and slides back every step). "Backwards" is against the net
    direction of travel, or, for a walk whose pelvis heading (from ``root_quat``, w x y z)
    turns by more than TURNING_WALK_DEG, against where the pelvis faces: a walk that turns
    round has no single direction of travel."""
    net = root_xy[-1] - root_xy[0]
    if len(root_xy) < 3:
        return []
    yaw = None
    if root_quat is not None:
        fwd = Rotation.from_quat(root_quat[:, [1, 2, 3, 0]]).apply([1.0, 0.0, 0.0])
        yaw = np.unwrap(np.arctan2(fwd[:, 1], fwd[:, 0]))
    if yaw is not None and np.degrees(np.ptp(yaw)) > TURNING_WALK_DEG:
        velocity = np.gradient(root_xy, 1.0 / fps, axis=0)
        speed = velocity[:, 0] * np.cos(yaw) + velocity[:, 1] * np.sin(yaw)
    elif np.linalg.norm(net) < 0.1:
        return []
    else:
        speed = np.gradient(root_xy @ (net / np.linalg.norm(net)), 1.0 / fps)
    back = speed < -BACKTRACK_SPEED_M_S
    if back.mean() <= BACKTRACK_MAX_FRACTION:
        return []
    where = np.flatnonzero(back)
    return [Defect("root_backtracking",
                   (int(source_frames[where[0]]), int(source_frames[where[-1]])),
                   f"the root moves backwards (faster than {BACKTRACK_SPEED_M_S} m/s against "
                   f"the direction of travel) in {where.size} of {len(speed)} frames",
                   "kept, but this is not a clean walk")]


def _limit_excess(layout: JointLayout, angles: np.ndarray) -> dict[str, float]:
    lo, hi = layout.joint_range[:, 0], layout.joint_range[:, 1]
    excess = np.maximum(lo - angles, angles - hi).max(axis=0)
    return {name: float(np.degrees(e)) for name, e in zip(layout.joint_names, excess) if e > 0}


def load_motion(path: str | Path, model: mujoco.MjModel | None = None,
                config: RetargetConfig = RetargetConfig()) -> RetargetResult:
    """Read, validate and retarget a BVH file."""
    return retarget_clip(read_bvh(path), model, config)
