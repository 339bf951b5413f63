"""Render a take's head camera, simulate its VIO and write the recording.

Per frame t (stamp = frame 0's stamp + t / 30 s), in this order: the camera image, its
CameraInfo, the VIO odometry at the image time, and the ground truth: joint states (the 54
hinge angles and velocities, humanoid order), root pose, head-camera pose (the ``head_camera``
site, ROS optical frame) and every object's pose. /take/info (transient-local) is written
once, first.
"""

from __future__ import annotations

import time
from pathlib import Path

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from ego_pose_ros import recording as rec
from ego_pose_ros.dataset.take import FPS
from ego_pose_ros.dataset.vio import VioNoise, simulate_vio
from ego_pose_ros.humanoid.camera import CameraIntrinsics
from ego_pose_ros.humanoid.kinematics import finite_difference_qvel
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.scene.assemble import build_scene

STAMP_BASE_NS = 1_735_689_600 * 10**9  # 2025-01-01T00:00:00Z: frame 0 of every take


def stamp_ns(frame: int) -> int:
    """The header stamp of a take's frame (30 fps from STAMP_BASE_NS)."""
    return STAMP_BASE_NS + frame * 1_000_000_000 // int(FPS)


def head_camera_track(model, layout: JointLayout, qpos: np.ndarray):
    """True head-camera positions (T, 3) and rotation matrices (T, 3, 3), optical frame."""
    data = mujoco.MjData(model)
    pos = np.empty((len(qpos), 3))
    mat = np.empty((len(qpos), 3, 3))
    for t, q in enumerate(qpos):
        data.qpos[:layout.nq] = q
        mujoco.mj_kinematics(model, data)
        pos[t] = data.site_xpos[layout.head_camera_site]
        mat[t] = data.site_xmat[layout.head_camera_site].reshape(3, 3)
    return pos, mat


def take_info(take, entry: dict, intrinsics: CameraIntrinsics, noise: VioNoise,
              layout: JointLayout) -> dict:
    return {
        "id": entry["id"], "action": take.action, "subject": take.subject,
        "source_clips": sorted(set(take.source_clips)), "split": entry["split"],
        "cross_subject_split": entry["cross_subject_split"], "seed": entry["seed"],
        "fps": take.fps, "frames": take.num_frames,
        "synthetic_ranges": take.synthetic_ranges(),
        "steered_ranges": take.steered_ranges(),
        "objects": [o.describe() for o in take.objects],
        "camera": {"width": intrinsics.width, "height": intrinsics.height,
                   "fovy_deg": intrinsics.fovy_deg},
        "vio_noise": noise.describe(), "joint_names": list(layout.joint_names),
        **take.info,
    }


def record_take(path: Path, take, entry: dict, options: dict, model: mujoco.MjModel,
                layout: JointLayout) -> dict:
    """Write ``take`` (built on the humanoid ``model``) to the recording ``path``; returns
    timing numbers."""

    scene, objects = build_scene(take.objects)
    intrinsics = CameraIntrinsics(options["width"], options["height"],
                                  float(scene.cam_fovy[layout.head_camera]))
    noise = VioNoise(enabled=options["vio_noise"])
    cam_pos, cam_mat = head_camera_track(scene, layout, take.qpos)
    vio = simulate_vio(cam_pos, cam_mat, take.fps, noise,
                       np.random.default_rng(list(entry["seed"]) + [1]))
    qvel = finite_difference_qvel(model, take.qpos, 1.0 / take.fps)
    data = mujoco.MjData(scene)
    render_s = 0.0
    with rec.RecordingWriter(path, compressed_images=options["compressed"]) as writer, \
            mujoco.Renderer(scene, height=intrinsics.height, width=intrinsics.width) as renderer:
        writer.write_take_info(stamp_ns(0), take_info(take, entry, intrinsics, noise, layout))
        K = intrinsics.matrix()
        names = list(layout.joint_names)
        for t in range(take.num_frames):
            stamp = stamp_ns(t)
            data.qpos[:layout.nq] = take.qpos[t]
            for name, adr in objects.free_qpos.items():
                data.qpos[adr:adr + 7] = take.object_poses[name][t]
            mujoco.mj_kinematics(scene, data)
            mujoco.mj_camlight(scene, data)
            t0 = time.perf_counter()
            renderer.update_scene(data, camera=layout.head_camera)
            image = renderer.render()
            render_s += time.perf_counter() - t0
            writer.write_image(stamp, image)
            writer.write_camera_info(stamp, K, intrinsics.width, intrinsics.height)
            writer.write_odometry(stamp, vio.position[t], vio.quat_wxyz[t],
                                  vio.linear_velocity[t], vio.angular_velocity[t])
            writer.write_joint_state(stamp, names, layout.joint_angles(take.qpos[t]),
                                     layout.joint_velocities(qvel[t]))
            writer.write_pose(rec.GT_ROOT, stamp, layout.root_pos(take.qpos[t]),
                              layout.root_quat(take.qpos[t]))
            x, y, z, w = Rotation.from_matrix(cam_mat[t]).as_quat()
            writer.write_pose(rec.GT_HEAD, stamp, cam_pos[t], np.array([w, x, y, z]))
            for name, poses in take.object_poses.items():
                writer.write_pose(rec.gt_object_topic(name), stamp, poses[t, :3], poses[t, 3:])
    return {"render_fps": take.num_frames / max(render_s, 1e-9)}

