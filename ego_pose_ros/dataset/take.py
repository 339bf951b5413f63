"""One take as the builder makes it (dataset/takes.py) and the recorder writes it
(dataset/record.py): the humanoid's poses, the objects and their poses, and which frames are
synthesised or steered."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ego_pose_ros.scene.objects import SceneObject

FPS = 30.0


class TakeRejected(ValueError):
    """The drawn take is not valid (interpenetration, leaves the room): draw again."""


@dataclass
class Take:
    action: str
    qpos: np.ndarray  # (T, nq) humanoid
    synthetic: np.ndarray  # (T,) bool: the pose is synthesised (IK, blends, key poses)
    objects: list[SceneObject]
    object_poses: dict[str, np.ndarray]  # name -> (T, 7) position and quaternion (w x y z)
    source_clips: list[str]
    subject: str
    fps: float = FPS
    info: dict = field(default_factory=dict)
    added_yaw: np.ndarray | None = None
    """(T,) the synthesised heading change from each frame to the next (rad; the pose is
    captured motion, its path is not); None: none."""

    @property
    def num_frames(self) -> int:
        return int(self.qpos.shape[0])

    @property
    def steered(self) -> np.ndarray:
        """(T,) bool: a synthesised yaw rate turned the heading from this frame to the next."""
        if self.added_yaw is None:
            return np.zeros(self.num_frames, bool)
        return self.added_yaw != 0.0

    def synthetic_ranges(self) -> list[list[int]]:
        """[first, last] frame ranges (inclusive) that are synthesised."""
        return _ranges(self.synthetic)

    def steered_ranges(self) -> list[list[int]]:
        """[first, last] frame ranges (inclusive) whose heading a synthesised yaw changed."""
        return _ranges(self.steered)


def _ranges(flags: np.ndarray) -> list[list[int]]:
    out, start = [], None
    for t, s in enumerate(flags):
        if s and start is None:
            start = t
        if not s and start is not None:
            out.append([start, t - 1])
            start = None
    if start is not None:
        out.append([start, len(flags) - 1])
    return out
