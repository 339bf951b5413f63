"""Finding defects in a BVH clip before it is retargeted.

Real mocap is not clean. The checks here look for what the shipped CMU walks actually contain
(root teleports, Euler-angle flips, a missing or extra rest frame, a different skeleton) and
return :class:`Defect` records; :func:`continuous_segments` says which frames can be kept.
Thresholds are physical: no person moves their pelvis faster than MAX_ROOT_SPEED or turns a
joint faster than MAX_JOINT_SPEED.
"""

from __future__ import annotations

import numpy as np

from ego_pose_ros.bvh import BvhClip, BvhSkeleton
from ego_pose_ros.motion.motion import Defect

MAX_ROOT_SPEED_M_S = 10.0  # faster than a sprint: a capture glitch
MAX_JOINT_SPEED_DEG_S = 1500.0  # about three times the peak joint speed of walking
EULER_FLIP_DEG = 30.0  # a channel that jumps this much in one frame ...
EULER_FLIP_GEODESIC_DEG = 10.0  # ... while the rotation itself barely changes
REST_POSE_MAX_DEG = 5.0  # frame 0 counts as the added T-pose if no angle exceeds this
SKELETON_TOLERANCE_M = 0.001
MIN_SEGMENT_S = 0.5
BLEND_WINDOW_S = 0.1  # pose jumps this soon after the rest frame are a blend from it


def is_rest_frame(clip: BvhClip, arm_joints: list[str], frame: int = 0) -> bool:
    """True when ``frame`` holds the arms straight out (every rotation channel of
    ``arm_joints`` within REST_POSE_MAX_DEG of zero): the T-pose, which a walk never shows.
    (Legs and fingers are not checked: the converted files leave a few degrees there.)"""
    joints = [clip.skeleton.joints[clip.skeleton.index(n)] for n in arm_joints]
    cols = [j.channel_start + j.channels.index(c) for j in joints
            for c in j.channels if c.endswith("rotation")]
    return bool(np.all(np.abs(clip.frames[frame, cols]) < REST_POSE_MAX_DEG))


def root_jumps(clip: BvhClip, units_to_m: float,
               max_speed: float = MAX_ROOT_SPEED_M_S) -> list[Defect]:
    """Frames where the root moves faster than ``max_speed`` (m/s)."""
    step = np.linalg.norm(np.diff(clip.root_positions(), axis=0), axis=1) * units_to_m
    speed = step * clip.fps
    return [Defect("root_jump", (int(i), int(i) + 1),
                   f"the root moves {step[i]:.2f} m between frames {i} and {i + 1} "
                   f"({speed[i]:.0f} m/s; the limit is {max_speed:g} m/s)", "")
            for i in np.flatnonzero(speed > max_speed)]


def pose_jumps_and_flips(clip: BvhClip, joints: list[str],
                         max_speed_deg_s: float = MAX_JOINT_SPEED_DEG_S,
                         ) -> tuple[list[Defect], list[Defect]]:
    """Joint rotations that jump (a glitch), and Euler channels that flip while the rotation
    stays continuous (harmless once rotations are handled as rotations, but reported)."""
    jumps, flips = [], []
    max_step = np.radians(max_speed_deg_s) / clip.fps
    for name in joints:
        i = clip.skeleton.index(name)
        joint = clip.skeleton.joints[i]
        rot = clip.local_rotations(i)
        geodesic = (rot[:-1].inv() * rot[1:]).magnitude()
        for t in np.flatnonzero(geodesic > max_step):
            jumps.append(Defect("pose_jump", (int(t), int(t) + 1),
                                f"joint {name} turns {np.degrees(geodesic[t]):.0f} deg in one "
                                f"frame (limit {max_speed_deg_s:g} deg/s)", ""))
        cols = [joint.channel_start + joint.channels.index(c) for c in joint.channels
                if c.endswith("rotation")]
        channel_step = np.abs(np.diff(clip.frames[:, cols], axis=0)).max(axis=1)
        flip = (channel_step > EULER_FLIP_DEG) & (np.degrees(geodesic) < EULER_FLIP_GEODESIC_DEG)
        if flip.any():
            where = np.flatnonzero(flip)
            flips.append(Defect(
                "euler_flip", (int(where[0]), int(where[-1]) + 1),
                f"joint {name}: {where.size} frames where an Euler channel jumps by more than "
                f"{EULER_FLIP_DEG:g} deg while the rotation changes less than "
                f"{EULER_FLIP_GEODESIC_DEG:g} deg (gimbal-lock branch change)",
                "harmless: retargeting works on rotations, not on the file's Euler angles"))
    return jumps, flips


def skeleton_mismatch(skeleton: BvhSkeleton, reference: BvhSkeleton,
                      joints: list[str], units_to_m: float) -> list[Defect]:
    """Bones whose offsets differ from the skeleton the humanoid was built from."""
    out = []
    for name in joints:
        try:
            a = skeleton.joints[skeleton.index(name)].offset
        except KeyError:
            out.append(Defect("missing_joint", (), f"the file has no joint {name!r}",
                              "cannot retarget"))
            continue
        b = reference.joints[reference.index(name)].offset
        diff = np.linalg.norm(a - b) * units_to_m
        if diff > SKELETON_TOLERANCE_M:
            out.append(Defect("skeleton_mismatch", (),
                              f"bone {name!r} differs from the humanoid's by {diff * 100:.1f} cm",
                              "kept: the humanoid keeps its own bone lengths"))
    return out


def missing_joints(skeleton: BvhSkeleton, joints: list[str]) -> list[Defect]:
    """A ``missing_joint`` defect for each of ``joints`` that the skeleton lacks."""
    names = {j.name for j in skeleton.joints}
    return [Defect("missing_joint", (), f"the file has no joint {name!r}", "cannot retarget")
            for name in joints if name not in names]


def continuous_segments(num_frames: int, first: int, cuts: list[Defect],
                        fps: float) -> list[tuple[int, int]]:
    """Frame ranges [start, end) from ``first`` to ``num_frames`` split at each defect's
    frame pair, keeping those at least MIN_SEGMENT_S long."""
    bounds = sorted({d.frames[1] for d in cuts if d.frames and d.frames[1] > first})
    starts = [first] + bounds
    ends = bounds + [num_frames]
    return [(s, e) for s, e in zip(starts, ends) if (e - s) / fps >= MIN_SEGMENT_S]


def label_blend_from_rest(jumps: list[Defect], first: int, fps: float,
                          max_speed_deg_s: float = MAX_JOINT_SPEED_DEG_S) -> list[Defect]:
    """Merge the pose jumps right after the rest frame into one ``blend_from_rest`` defect:
    the converted CMU files interpolate from the T-pose into the motion over a few frames."""
    window = first + BLEND_WINDOW_S * fps
    early = [d for d in jumps if d.frames[1] <= window]
    if not early:
        return jumps
    last = max(d.frames[1] for d in early)
    joints = sorted({d.detail.split()[1] for d in early})
    blend = Defect("blend_from_rest", (first, last),
                   f"frames {first}..{last - 1} swing {', '.join(joints)} faster than "
                   f"{max_speed_deg_s:g} deg/s: an interpolation from the rest pose, "
                   "not motion", "")
    return [blend] + [d for d in jumps if d.frames[1] > window]


def merge_pose_jumps(jumps: list[Defect]) -> list[Defect]:
    """One ``pose_jump`` defect per glitch: jumps in overlapping or adjacent frames, whichever
    joints they hit, become one record naming the joints and the largest turn."""
    other = [d for d in jumps if d.kind != "pose_jump"]
    pose = sorted((d for d in jumps if d.kind == "pose_jump"), key=lambda d: d.frames)
    groups: list[list[Defect]] = []
    for d in pose:
        if groups and d.frames[0] <= max(g.frames[1] for g in groups[-1]):
            groups[-1].append(d)
        else:
            groups.append([d])
    merged = []
    for g in groups:
        first, last = min(d.frames[0] for d in g), max(d.frames[1] for d in g)
        joints = sorted({d.detail.split()[1] for d in g})
        worst = max(float(d.detail.split(" turns ")[1].split()[0]) for d in g)
        limit = g[0].detail.split("(limit ")[1]
        merged.append(Defect("pose_jump", (first, last),
                             f"frames {first}..{last}: {', '.join(joints)} turn up to "
                             f"{worst:.0f} deg in one frame (limit {limit}", ""))
    return other + merged
