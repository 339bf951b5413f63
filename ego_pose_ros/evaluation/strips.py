"""Side-by-side renderings of one take: the ground truth and each method's estimate.

An H.264 video (one panel per method, labelled) and a JPEG strip (a row per method, a column
per sampled frame), both rendered off-screen by MuJoCo in the take's true scene (objects at
their true poses of frame 0), every panel from the same camera following the true pelvis.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import mujoco
import numpy as np

from ego_pose_ros.atomic import replacing
from ego_pose_ros.evaluation.video import label_panel, write_video
from ego_pose_ros.scene.assemble import build_scene
from ego_pose_ros.scene.objects import SceneObject

PANEL = (256, 192)  # width, height of one method's view (multiples of 16, for H.264)


def render_methods(objects: list[SceneObject], qpos: dict[str, np.ndarray], nq: int,
                   follow: str = "ground_truth", stride: int = 1) -> dict[str, np.ndarray]:
    """Method name -> (ceil(T / stride), H, W, 3) frames of its humanoid in the true scene,
    every ``stride``-th frame. Every view looks at where ``follow``'s pelvis is (so a
    drifting estimate is seen drifting), from a fixed direction; the walls and ceiling are
    hidden."""
    model, _ = build_scene(objects)
    for g in range(model.ngeom):
        name = model.geom(g).name
        if name.startswith("wall") or name == "ceiling":
            model.geom_rgba[g, 3] = 0.0
    w, h = PANEL
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.azimuth, camera.elevation, camera.distance = 135.0, -30.0, 4.0
    target = qpos.get(follow, next(iter(qpos.values())))[:, :3]
    data = mujoco.MjData(model)
    out = {}
    with mujoco.Renderer(model, height=h, width=w) as renderer:
        for name, q in qpos.items():
            frames = []
            for t in range(0, len(q), stride):
                data.qpos[:] = model.qpos0
                data.qpos[:nq] = q[t]
                mujoco.mj_forward(model, data)
                camera.lookat[:] = [target[t, 0], target[t, 1], 0.8]
                renderer.update_scene(data, camera=camera)
                frames.append(renderer.render())
            out[name] = np.stack(frames)
    return out


def write_comparison(video: str | Path, strip: str | Path, objects: list[SceneObject],
                     qpos: dict[str, np.ndarray], nq: int, fps: float = 30.0,
                     columns: int = 6, stride: int = 1) -> None:
    """``qpos``: method name -> (T, nq), the first usually the ground truth; ``stride``:
    every stride-th frame only, the video at fps / stride (the same duration)."""
    frames = render_methods(objects, qpos, nq, stride=stride)
    fps = fps / stride
    names = list(frames)
    T = min(len(f) for f in frames.values())
    video_frames = (np.concatenate([label_panel(frames[n][t], [n]) for n in names], axis=1)
                    for t in range(T))
    w, h = PANEL
    write_video(video, video_frames, fps, (w * len(names), h))
    picks = np.linspace(0, T - 1, columns).round().astype(int)
    rows = [np.concatenate([label_panel(frames[n][t], [f"{n} t={t / fps:.1f}s"]) for t in picks],
                           axis=1) for n in names]
    image = np.concatenate(rows, axis=0)
    strip = Path(strip)
    with replacing(strip) as tmp:
        if not cv2.imwrite(tmp, cv2.cvtColor(image, cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_JPEG_QUALITY, 85]):
            raise OSError(f"could not write {strip}")
