"""Write the humanoid's MJCF from the BVH rest skeleton and :mod:`spec`.

The shipped ``assets/humanoid.xml`` is this module's output for the shipped CMU skeleton
(``ego_pose build-humanoid`` rewrites it; a test checks that the two agree).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
from scipy.spatial.transform import Rotation

from ego_pose_ros.bvh import BvhSkeleton
from ego_pose_ros.humanoid import spec


def _fmt(values) -> str:
    return " ".join(f"{float(v):.8g}" for v in np.atleast_1d(values))


def bvh_offset_m(skeleton: BvhSkeleton, body: spec.BodySpec) -> np.ndarray:
    """The body's origin relative to its parent body's origin, world axes, metres."""
    chain = list(body.bvh_parent_chain) + [body.bvh]
    total = sum(skeleton.joints[skeleton.index(name)].offset for name in chain)
    return spec.BVH_TO_WORLD @ total * spec.BVH_UNITS_TO_M


def head_camera_axes() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(right, up, forward) unit vectors of the head camera in the head frame."""
    pitch = np.radians(spec.HEAD_CAMERA_PITCH_DEG)
    forward = np.array([np.cos(pitch), 0.0, -np.sin(pitch)])
    up = np.array([np.sin(pitch), 0.0, np.cos(pitch)])
    right = np.cross(forward, up)
    return right, up, forward


def _mujoco_quat(matrix: np.ndarray) -> np.ndarray:
    x, y, z, w = Rotation.from_matrix(matrix).as_quat()
    return np.array([w, x, y, z])


def _limb_geom(parent: ET.Element, name: str, start, end, radius: float, mass: float) -> None:
    start, end = np.asarray(start, float), np.asarray(end, float)
    axis = (end - start) / np.linalg.norm(end - start)
    # Pull the ends in so that the capsule's round caps end near the joint centres.
    a, b = start + 0.5 * radius * axis, end - radius * axis
    ET.SubElement(parent, "geom", name=f"{name}_geom", type="capsule", size=_fmt(radius),
                  fromto=_fmt(np.concatenate([a, b])), mass=_fmt(mass))


def _body_geoms(el: ET.Element, body: spec.BodySpec, skeleton: BvhSkeleton,
                children: list[spec.BodySpec]) -> None:
    mass = body.mass_fraction * spec.TOTAL_MASS_KG
    kind = body.name.split("_", 1)[-1]
    if body.name == "pelvis":
        ET.SubElement(el, "geom", name="pelvis_geom", type="capsule", size="0.09",
                      fromto="0 -0.07 0.05 0 0.07 0.05", mass=_fmt(mass))
        z = spec.GLUTES_BOTTOM + spec.GLUTES_RADIUS
        ET.SubElement(el, "geom", name="glutes_geom", type="capsule",
                      size=_fmt(spec.GLUTES_RADIUS),
                      fromto=_fmt([spec.GLUTES_X, -spec.GLUTES_HALF_WIDTH, z,
                                   spec.GLUTES_X, spec.GLUTES_HALF_WIDTH, z]), mass="0")
    elif body.name == "abdomen":
        ET.SubElement(el, "geom", name="abdomen_geom", type="capsule", size="0.085",
                      fromto="0 -0.07 0.06 0 0.07 0.06", mass=_fmt(mass))
    elif body.name == "chest":
        ET.SubElement(el, "geom", name="chest_geom", type="capsule", size="0.1",
                      fromto="0 -0.08 0.12 0 0.08 0.12", mass=_fmt(mass))
    elif body.name == "head":
        ET.SubElement(el, "geom", name="head_geom", type="sphere", size="0.095",
                      pos="0.02 0 0.09", mass=_fmt(mass))
    elif kind == "foot":
        bvh = skeleton.joints[skeleton.index(body.bvh)]
        toe = spec.BVH_TO_WORLD @ bvh.end_site * spec.BVH_UNITS_TO_M
        back, front = -spec.FOOT_HEEL_BACK, toe[0] + spec.FOOT_TOE_FRONT
        half = np.array([(front - back) / 2, spec.FOOT_HALF_WIDTH, 0.03])
        centre = np.array([(front + back) / 2, toe[1] / 2, -spec.FOOT_SOLE_DEPTH + half[2]])
        ET.SubElement(el, "geom", name=f"{body.name}_geom", type="box", size=_fmt(half),
                      pos=_fmt(centre), mass=_fmt(mass))
        sole = -spec.FOOT_SOLE_DEPTH
        heel_site, toe_site = spec.FOOT_SITES[body.name]
        ET.SubElement(el, "site", name=heel_site, pos=_fmt([back + 0.01, toe[1] / 2, sole]),
                      size="0.01")
        ET.SubElement(el, "site", name=toe_site, pos=_fmt([front - 0.01, toe[1] / 2, sole]),
                      size="0.01")
    elif kind == "hand":
        bvh_index = skeleton.index(body.bvh)
        mid = [j for j in skeleton.children(bvh_index) if "Mid" in skeleton.joints[j].name]
        tip = spec.BVH_TO_WORLD @ skeleton.joints[mid[0]].offset * spec.BVH_UNITS_TO_M
        _limb_geom(el, body.name, np.zeros(3), tip, spec.CAPSULE_RADIUS["hand"], mass)
    else:
        (child,) = children
        _limb_geom(el, body.name, np.zeros(3), bvh_offset_m(skeleton, child),
                   spec.CAPSULE_RADIUS[kind], mass)


def build_mjcf(skeleton: BvhSkeleton) -> str:
    """The humanoid MJCF (a string) for a CMU-layout BVH rest skeleton."""
    root = ET.Element("mujoco", model="ego_pose_humanoid")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    # implicitfast integrates joint damping implicitly: the PD's D term lives in the joints'
    # damping (kd), which an explicit step at 450 Hz cannot keep stable for light feet and
    # hands (kd dt / inertia > 2); the actuators apply the P term.
    ET.SubElement(root, "option", timestep=f"{spec.PHYSICS_TIMESTEP_S:.10f}",
                  integrator="implicitfast")
    ET.SubElement(root, "size", nuser_actuator="2")
    visual = ET.SubElement(root, "visual")
    # Software rendering: no shadow map and no multisampling (DESIGN.md section 5).
    ET.SubElement(visual, "quality", shadowsize="0", offsamples="0")
    ET.SubElement(visual, "global", offwidth="640", offheight="480")
    ET.SubElement(visual, "headlight", ambient="0.4 0.4 0.4", diffuse="0.5 0.5 0.5")

    default = ET.SubElement(root, "default")
    ET.SubElement(default, "joint", type="hinge", armature="0.01", limited="true")
    # Body geoms touch the floor and objects (conaffinity 1 there) but not each other.
    ET.SubElement(default, "geom", contype="1", conaffinity="0", condim="3",
                  friction="1 0.005 0.0001", rgba="0.75 0.6 0.5 1")
    ET.SubElement(default, "motor", ctrllimited="true")

    asset = ET.SubElement(root, "asset")
    ET.SubElement(asset, "texture", name="grid", type="2d", builtin="checker",
                  rgb1="0.32 0.36 0.4", rgb2="0.55 0.58 0.6", width="512", height="512")
    ET.SubElement(asset, "material", name="grid", texture="grid", texrepeat="8 8",
                  reflectance="0")

    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", name="sun", directional="true", castshadow="false",
                  pos="0 0 5", dir="-0.3 0.2 -1", diffuse="0.6 0.6 0.6")
    ET.SubElement(world, "geom", name="floor", type="plane", size="0 0 0.05", material="grid",
                  contype="1", conaffinity="1")

    actuators = []
    elements: dict[str, ET.Element] = {}
    for body in spec.BODIES:
        children = [b for b in spec.BODIES if b.parent == body.name]
        if body.parent is None:
            el = ET.SubElement(world, "body", name=body.name, pos="0 0 1")
            ET.SubElement(el, "freejoint", name="root")
            ET.SubElement(el, "camera", name="third_person", mode="trackcom",
                          pos="2.6 -2.6 0.9", xyaxes="0.7071 0.7071 0 -0.17 0.17 0.97")
        else:
            el = ET.SubElement(elements[body.parent], "body", name=body.name,
                               pos=_fmt(bvh_offset_m(skeleton, body)))
            for axis in body.hinge_order:
                lo, hi = np.radians(body.joint_range_deg(axis))
                name = f"{body.name}_{axis}"
                kp, kd = spec.gains(body)
                ET.SubElement(el, "joint", name=name, axis=_fmt(np.eye(3)["xyz".index(axis)]),
                              range=_fmt([lo, hi]), damping=_fmt(kd))
                actuators.append((name, kp, kd))
        elements[body.name] = el
        _body_geoms(el, body, skeleton, children)
        if body.name == "head":
            right, up, forward = head_camera_axes()
            pos = _fmt(spec.HEAD_CAMERA_POS)
            ET.SubElement(el, "camera", name="head_camera", pos=pos,
                          xyaxes=_fmt(np.concatenate([right, up])),
                          fovy=_fmt(spec.HEAD_CAMERA_FOVY_DEG))
            # The same camera in the ROS optical convention: x right, y down, z forward.
            optical = np.column_stack([right, -up, forward])
            ET.SubElement(el, "site", name="head_camera", pos=pos,
                          quat=_fmt(_mujoco_quat(optical)), size="0.01")

    act = ET.SubElement(root, "actuator")
    for name, kp, kd in actuators:
        limit = kp * spec.TORQUE_LIMIT_RAD
        ET.SubElement(act, "motor", name=name, joint=name, gear="1",
                      ctrlrange=_fmt([-limit, limit]), user=_fmt([kp, kd]))

    ET.indent(root, space="  ")
    header = (
        "<!-- Generated by `ego_pose build-humanoid` from the CMU BVH rest skeleton and\n"
        "     ego_pose_ros/humanoid/spec.py. Edit those, not this file. -->\n"
    )
    return header + ET.tostring(root, encoding="unicode") + "\n"
