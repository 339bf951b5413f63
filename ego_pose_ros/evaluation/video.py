"""Off-screen videos of humanoid motion (MuJoCo's Renderer, H.264 through imageio-ffmpeg).

Set MUJOCO_GL=egl before mujoco is imported for head-less rendering (the CLI does).
"""

from __future__ import annotations

from pathlib import Path

import imageio_ffmpeg
import mujoco
import numpy as np

from ego_pose_ros.atomic import replacing


def render_frames(model: mujoco.MjModel, qpos: np.ndarray, camera: str = "third_person",
                  width: int = 320, height: int = 240):
    """Yield one (height, width, 3) uint8 image per row of ``qpos``."""
    data = mujoco.MjData(model)
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        for q in np.atleast_2d(qpos):
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            yield renderer.render()


def write_video(path: str | Path, frames, fps: float, size: tuple[int, int]) -> int:
    """Write frames (an iterable of HxWx3 uint8) as H.264 mp4, atomically; returns the count."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    count = 0
    with replacing(path) as tmp:
        writer = imageio_ffmpeg.write_frames(tmp, size, fps=fps, codec="libx264",
                                             pix_fmt_out="yuv420p", macro_block_size=16,
                                             output_params=["-loglevel", "error"])
        writer.send(None)
        for frame in frames:
            writer.send(np.ascontiguousarray(frame))
            count += 1
        writer.close()
    return count


def render_motion(path: str | Path, model: mujoco.MjModel, qpos: np.ndarray, fps: float,
                  width: int = 320, height: int = 240, camera: str = "third_person") -> int:
    return write_video(path, render_frames(model, qpos, camera, width, height), fps,
                       (width, height))


def label_panel(image: np.ndarray, lines: list[str]) -> np.ndarray:
    """White text in the top-left corner of a rendered panel, on a dark band across it, sized
    to the panel (legible at any size; every video and strip of the package labels so)."""
    import cv2

    image = np.ascontiguousarray(image)
    scale = max(0.5, image.shape[0] / 600.0)
    thick = max(1, int(round(2 * scale)))
    step = int(32 * scale)
    cv2.rectangle(image, (0, 0), (image.shape[1], step * len(lines) + int(10 * scale)),
                  (20, 20, 20), -1)
    for i, text in enumerate(lines):
        cv2.putText(image, text, (int(10 * scale), step * (i + 1)), cv2.FONT_HERSHEY_SIMPLEX,
                    scale * 0.8, (255, 255, 255), thick, cv2.LINE_AA)
    return image
