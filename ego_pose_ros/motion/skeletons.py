"""The two BVH skeletons retargeting knows (motion/retarget.py's docstring): how each one's
joints drive the humanoid's bodies (:class:`SkeletonMap`), and each body's world rotation and
position over a clip (:func:`source_bodies`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from ego_pose_ros.bvh import BvhClip
from ego_pose_ros.humanoid import spec
from ego_pose_ros.humanoid.kinematics import forward_kinematics
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import reference_skeleton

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
