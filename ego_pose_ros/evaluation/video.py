"""Off-screen videos of humanoid motion (MuJoCo's Renderer, H.264 through imageio-ffmpeg),
and `ego_pose run`'s estimate beside the ground truth.

Set MUJOCO_GL=egl before mujoco is imported for head-less rendering (the CLI does).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import imageio_ffmpeg
import mujoco
import numpy as np

from ego_pose_ros import recording as rec
from ego_pose_ros.atomic import replacing
from ego_pose_ros.launcher import RunError
from ego_pose_ros.scene.assemble import build_scene
from ego_pose_ros.scene.objects import SceneObject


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


VIDEO_SIZE = (1280, 480)  # the whole video: two panels side by side


def parse_size(text: str) -> tuple[int, int]:
    """'1280x480' -> (1280, 480): an even width (two panels) of at least 320, height >= 120."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise RunError(f"--size must be WIDTHxHEIGHT in pixels (e.g. 1280x480), found "
                       f"{text!r}") from None
    if w < 320 or h < 120 or w % 4:
        raise RunError(f"--size must be at least 320x120 with a width divisible by 4 (two "
                       f"panels of even width), found {text!r}")
    return w, h


def render_comparison(path: Path, bag: Path, result: dict,
                      size: tuple[int, int] = VIDEO_SIZE) -> int:
    """Estimate (left) beside ground truth (right), third-person camera following the truth,
    the objects where each simulation has them; each panel labelled (what it is, the frame,
    the time)."""

    info = rec.read_recording(bag, images=False)
    objects = [SceneObject.from_description(o) for o in info.info.get("objects", [])]
    scene, layout_objects = build_scene(objects)
    data = mujoco.MjData(scene)
    index = {s: i for i, s in enumerate(info.gt_stamps_ns.tolist())}
    scene.geom_rgba[scene.geom("ceiling").id, 3] = 0.0  # seen from above
    scene.vis.global_.offwidth = max(scene.vis.global_.offwidth, size[0] // 2)
    scene.vis.global_.offheight = max(scene.vis.global_.offheight, size[1])

    width, height = size[0] // 2, size[1]
    mode = result.get("mode", "policy")
    titles = (f"estimate ({'physics policy' if mode == 'policy' else mode})", "ground truth")

    def frames():
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.distance, cam.elevation, cam.azimuth = 4.0, -20.0, 135.0
        with mujoco.Renderer(scene, height=height, width=width) as renderer:
            t0 = result["stamps"][0] if result["stamps"] else 0
            # each frame's row of the recording (a replay of several passes repeats them)
            rows = result.get("gt_rows") or [index[s] for s in result["stamps"]]
            for k, (stamp, row, est, gt) in enumerate(zip(result["stamps"], rows,
                                                          result["est_qpos"],
                                                          result["gt_qpos"])):
                images = []
                for title, q in zip(titles, (est, gt)):
                    data.qpos[:len(q)] = q
                    for name, adr in layout_objects.free_qpos.items():
                        o = info.objects[name]
                        data.qpos[adr:adr + 3] = o["position"][row]
                        data.qpos[adr + 3:adr + 7] = o["quat_wxyz"][row]
                    mujoco.mj_forward(scene, data)
                    # from the room's centre side, so that no wall is in between
                    cam.lookat[:] = [gt[0], gt[1], 0.9]
                    cam.azimuth = float(np.degrees(np.arctan2(gt[1], gt[0])))
                    renderer.update_scene(data, cam)
                    images.append(label_panel(renderer.render().copy(), [
                        title, f"frame {k}  t {(stamp - t0) / 1e9:5.2f} s"]))
                yield np.concatenate(images, axis=1)

    return write_video(path, frames(), 30.0, (2 * width, height))
