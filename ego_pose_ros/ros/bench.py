"""Timing of the message conversions one frame costs the graph (for `ego_pose bench`).

Per image, the nodes convert: the image in (camera_vio_node and object_pose_node), the flow
out and in, the kinematic pose out and in (joint state, root, visual context), and the
physics node's outputs (joint state, root, 19 body poses).
"""

from __future__ import annotations

import time

import numpy as np
from geometry_msgs.msg import PoseArray

from ego_pose_ros.ros import convert


def conversion_times_ms(rgb: np.ndarray, flow: np.ndarray, joint_names: tuple[str, ...],
                        body_pos: np.ndarray, body_quat: np.ndarray, phi: np.ndarray,
                        frames: int = 200) -> np.ndarray:
    """Milliseconds per frame of every conversion one frame needs, ``frames`` times."""
    J = len(joint_names)
    angles, vel = np.zeros(J), np.zeros(J)
    out = np.empty(frames)
    for i in range(frames):
        stamp = 1_000_000 * (i + 1)
        t0 = time.perf_counter()
        image = convert.rgb_to_image(rgb, stamp, "head_camera")
        convert.image_to_rgb(image)
        convert.image_to_rgb(image)
        f = convert.array_to_float_image(flow.transpose(1, 2, 0), stamp, "head_camera")
        convert.float_image_to_array(f)
        js = convert.joint_state(joint_names, angles, vel, stamp)
        convert.joint_state_to_arrays(js, joint_names)
        root = convert.pose_stamped(body_pos[0], body_quat[0], stamp, "world")
        convert.pose_to_arrays(root.pose)
        ctx = convert.array_to_float_image(phi[None], stamp, "")
        convert.float_image_to_array(ctx)
        convert.joint_state(joint_names, angles, vel, stamp)
        convert.pose_stamped(body_pos[0], body_quat[0], stamp, "world")
        PoseArray(header=convert.header(stamp, "world"),
                  poses=[convert.arrays_to_pose(p, q) for p, q in zip(body_pos, body_quat)])
        out[i] = (time.perf_counter() - t0) * 1000
    return out
