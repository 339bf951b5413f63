"""The humanoid's design: which bodies, which BVH joint each follows, hinge order, limits,
PD gains, masses and collision shapes. Everything that :mod:`mjcf` writes comes from here.

Frames. The world is z up, metres. The CMU BVH is y up, centimetres, the figure facing +z;
``BVH_TO_WORLD`` maps a BVH vector to the world (BVH z -> world x, BVH x -> world y,
BVH y -> world z), so the figure faces +x with its left side towards +y. Every body frame is
aligned with the world in the rest (T) pose, as every BVH joint frame is in the BVH rest pose,
so a body's rotation relative to its parent is the BVH joint's rotation conjugated by
``BVH_TO_WORLD``.

Joints. Each body has a ball joint made of three hinges about its own x (forward), y (left)
and z (up) axes, applied in ``hinge_order`` (intrinsic). The orders were chosen by measuring,
over all 29 shipped CMU walks, which order keeps the middle angle furthest from the +-90 deg
gimbal singularity (the middle angle stays within 50 deg for every joint), with each joint's
large flexion axis first or last so that sitting (hip and knee near 90 deg) stays regular.

Limits are human ranges of motion (degrees, about the rest-pose axes, right side; the left side
mirrors x and z). They are what the physics enforces; mocap that exceeds them is reported by
``ego_pose inspect-motion``, not clipped.

Gains are the EgoPose humanoid's per-group kp/kd ratios (DESIGN.md section 6), collars taking
the shoulder-arm group, with a x2 multiplier instead of EgoPose's x0.5. At x0.5 the two ankles
give 400 N m/rad against the m g h of about 670 N m/rad of a 70 kg body whose centre of mass
stands 0.97 m high, and a neutral stance under PD at its own pose fell forward in 1.5-2.1 s; at
x1 and x1.5 it still fell in 1.7-2.6 s; at x2 both neutral poses (the T-pose and the walks'
mean posture, straight legs) stand 10 s (``ego_pose build-humanoid --check --json``:
``stands_s``). Torque limits are kp * TORQUE_LIMIT_RAD.

Masses follow de Leva (1996) segment fractions of a 70 kg adult: head+neck 6.94 %, upper /
middle / lower trunk 15.96 / 16.33 / 11.17 %, upper arm 2.71 %, forearm 1.62 %, hand 0.61 %,
thigh 14.16 %, shank 4.33 %, foot 1.37 %. The collars take 1 % each from the upper trunk, the
neck 1.5 % from the head.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BVH_TO_WORLD = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
BVH_UNITS_TO_M = 0.01
TOTAL_MASS_KG = 70.0
PD_GAIN_MULTIPLIER = 2.0  # see the module docstring: x0.5 (EgoPose's) cannot stand
TORQUE_LIMIT_RAD = 0.8  # torque limit = kp * this angle error
PHYSICS_TIMESTEP_S = 1.0 / 450.0
CONTROL_SUBSTEPS = 15  # 15 x 1/450 s = one 30 Hz control step

# Per-group gains before the multiplier (DESIGN.md section 6).
GAINS = {
    "spine": (1000.0, 100.0),
    "neck_head": (100.0, 10.0),
    "shoulder_arm": (400.0, 40.0),
    "forearm": (300.0, 30.0),
    "hand": (100.0, 10.0),
    "thigh": (500.0, 50.0),
    "shin": (500.0, 50.0),
    "foot": (400.0, 40.0),
}


@dataclass(frozen=True)
class BodySpec:
    """One rigid body of the humanoid.

    name: the body's name in the MJCF; its joints are ``<name>_x``, ``<name>_y``, ``<name>_z``.
    bvh: the BVH joint whose frame this body follows (its origin is that joint's centre).
    parent: the parent body's name, None for the root (which has a free joint).
    bvh_parent_chain: BVH joints between the parent's BVH joint and ``bvh`` that the
        humanoid drops (their rotation is folded into this body; the CMU buttocks never move).
    hinge_order: the order in which the three hinges are applied, e.g. "yzx".
    range_deg: (lo, hi) per axis x, y, z for the right or central body.
    gain_group: key into GAINS.
    mass_fraction: fraction of TOTAL_MASS_KG.
    side: "r", "l" or "" (central); left bodies mirror the x and z ranges.
    """

    name: str
    bvh: str
    parent: str | None
    hinge_order: str
    range_deg: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    gain_group: str
    mass_fraction: float
    side: str = ""
    bvh_parent_chain: tuple[str, ...] = ()

    def joint_range_deg(self, axis: str) -> tuple[float, float]:
        lo, hi = self.range_deg["xyz".index(axis)]
        if self.side == "l" and axis in "xz":
            return (-hi, -lo)
        return (lo, hi)


_SPINE = ((-30.0, 30.0), (-30.0, 45.0), (-45.0, 45.0))
_CENTRAL = [
    BodySpec("pelvis", "hip", None, "", ((0, 0), (0, 0), (0, 0)), "spine", 0.1117),
    BodySpec("abdomen", "abdomen", "pelvis", "yxz", _SPINE, "spine", 0.1633),
    BodySpec("chest", "chest", "abdomen", "yzx", _SPINE, "spine", 0.1396),
    BodySpec("neck", "neck", "chest", "zyx", ((-45, 45), (-50, 60), (-70, 70)), "neck_head",
             0.015),
    BodySpec("head", "head", "neck", "yzx", ((-40, 40), (-45, 45), (-60, 60)), "neck_head",
             0.0544),
]


def _sided(side: str) -> list[BodySpec]:
    s = side
    return [
        BodySpec(f"{s}_collar", f"{s}Collar", "chest", "zyx",
                 ((-20, 20), (-20, 20), (-20, 20)), "shoulder_arm", 0.01, s),
        # Arm along -y (right) in the rest pose: +x lowers it, +z swings it forward.
        BodySpec(f"{s}_upper_arm", f"{s}Shldr", f"{s}_collar", "zyx",
                 ((-90, 135), (-90, 90), (-60, 130)), "shoulder_arm", 0.0271, s),
        BodySpec(f"{s}_forearm", f"{s}ForeArm", f"{s}_upper_arm", "zyx",
                 ((-45, 45), (-90, 90), (-5, 150)), "forearm", 0.0162, s),
        BodySpec(f"{s}_hand", f"{s}Hand", f"{s}_forearm", "zxy",
                 ((-40, 40), (-90, 90), (-80, 80)), "hand", 0.0061, s),
        # Leg along -z in the rest pose: -y flexes the hip, +y flexes the knee and points
        # the toes down; +x adducts the right leg.
        BodySpec(f"{s}_thigh", f"{s}Thigh", "pelvis", "yzx",
                 ((-45, 30), (-120, 30), (-45, 45)), "thigh", 0.1416, s,
                 bvh_parent_chain=(f"{s}Buttock",)),
        BodySpec(f"{s}_shin", f"{s}Shin", f"{s}_thigh", "yxz",
                 ((-10, 10), (-5, 150), (-40, 40)), "shin", 0.0433, s),
        BodySpec(f"{s}_foot", f"{s}Foot", f"{s}_shin", "yxz",
                 ((-35, 35), (-25, 55), (-35, 35)), "foot", 0.0137, s),
    ]


BODIES: tuple[BodySpec, ...] = tuple(_CENTRAL + _sided("r") + _sided("l"))

# Feet, hands and head: the end effectors of the r_e reward and of the tables.
END_EFFECTORS = ("l_foot", "r_foot", "l_hand", "r_hand", "head")

# The 15 joints that E_mpjpe averages over (the body origins are the joint centres).
MPJPE_BODIES = (
    "pelvis", "neck", "head",
    "r_upper_arm", "r_forearm", "r_hand", "l_upper_arm", "l_forearm", "l_hand",
    "r_thigh", "r_shin", "r_foot", "l_thigh", "l_shin", "l_foot",
)

# Sole contact points of each foot (sites in the MJCF), for floor contact and foot skating.
FOOT_SITES = {
    "r_foot": ("r_heel", "r_toe"),
    "l_foot": ("l_heel", "l_toe"),
}

# Foot box, metres, in the foot frame: it runs from HEEL_BACK behind the ankle to
# TOE_FRONT beyond the BVH toe end site, and its sole lies SOLE_DEPTH below the ankle.
FOOT_HEEL_BACK = 0.06
FOOT_TOE_FRONT = 0.03
FOOT_SOLE_DEPTH = 0.075
FOOT_HALF_WIDTH = 0.045

# Capsule radii (metres) of the limb bodies; torso and head shapes are in mjcf.py.
CAPSULE_RADIUS = {
    "collar": 0.04,
    "upper_arm": 0.045,
    "forearm": 0.038,
    "hand": 0.035,
    "thigh": 0.075,
    "shin": 0.055,
    "neck": 0.05,
}

# What a seated body rests on behind its thighs: a massless capsule across the pelvis (the
# buttocks), pelvis frame, metres. In the seated pose of dataset/poses.py (pelvis upright,
# hips flexed 83 deg) the thighs slope down towards the knees, so their lowest surface lies
# under the knee ends, GLUTES_BOTTOM below the pelvis origin, and the hip ends 2.6 cm higher.
# Without this shape the body rested on those front ends alone and rocked back by 5.8 deg
# until the hip ends met the seat, its root 3.2 cm below the captured pelvis on every sit
# take of the test split (PD at the seated pose, the true chair, 2 s); with it, 0.4 cm.
# The bottom is the thighs' (a test holds them within 5 mm), so that both touch the seat
# together; massless, so that it changes nothing but the contacts.
GLUTES_RADIUS = 0.07
GLUTES_X = -0.03  # just behind the hip joints
GLUTES_HALF_WIDTH = 0.085  # the hip joints lie 8.8 cm either side
GLUTES_BOTTOM = -0.078

# The head-mounted camera: on the forehead, looking forward and HEAD_CAMERA_PITCH_DEG down.
HEAD_CAMERA_POS = (0.12, 0.0, 0.11)  # metres, head frame (forward, left, up)
HEAD_CAMERA_PITCH_DEG = 15.0
HEAD_CAMERA_FOVY_DEG = 80.0
HEAD_CAMERA_SIZE = (160, 120)  # width, height in pixels


def body(name: str) -> BodySpec:
    for b in BODIES:
        if b.name == name:
            return b
    raise KeyError(f"no humanoid body {name!r}; bodies are {[b.name for b in BODIES]}")


def gains(spec: BodySpec) -> tuple[float, float]:
    kp, kd = GAINS[spec.gain_group]
    return kp * PD_GAIN_MULTIPLIER, kd * PD_GAIN_MULTIPLIER
