"""Dense optical flow between consecutive camera frames (OpenCV's DIS), on a small grid.

Flow at frame t is the motion from frame t-1 to frame t (pixels of the camera image, x right,
y down), averaged over GRID_CELL x GRID_CELL pixel cells (cv2.INTER_AREA); frame 0 has
zero flow. A 160 x 120 camera gives a 2 x 30 x 40 grid.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ego_pose_ros.atomic import save_arrays_atomic
from ego_pose_ros.recording import iter_images

GRID_CELL = 4
DIS_PRESET = cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST


def _gray(image: np.ndarray) -> np.ndarray:
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3 \
            or image.shape[2] != 3:
        found = (f"{image.dtype} array of shape {image.shape}" if isinstance(image, np.ndarray)
                 else type(image).__name__)
        raise ValueError(f"expected an RGB image (H, W, 3) uint8, found {found}")
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


class FlowExtractor:
    """Streaming flow: feed images one by one, get each frame's flow grid (2, h, w)."""

    def __init__(self, cell: int = GRID_CELL):
        self.cell = cell
        self._dis = cv2.DISOpticalFlow_create(DIS_PRESET)
        self._previous: np.ndarray | None = None

    def reset(self) -> None:
        self._previous = None

    def step(self, image: np.ndarray) -> np.ndarray:
        gray = _gray(image)
        h, w = gray.shape
        if h % self.cell or w % self.cell:
            raise ValueError(f"image size {w}x{h} is not a multiple of the flow cell "
                             f"{self.cell}")
        if self._previous is None or self._previous.shape != gray.shape:
            flow = np.zeros((h, w, 2), np.float32)
        else:
            flow = self._dis.calc(self._previous, gray, None)
        self._previous = gray
        grid = cv2.resize(flow, (w // self.cell, h // self.cell), interpolation=cv2.INTER_AREA)
        return np.ascontiguousarray(grid.transpose(2, 0, 1), dtype=np.float32)


def flow_sequence(images) -> np.ndarray:
    """(T, 2, h, w) flow grids of a sequence of RGB images."""
    extractor = FlowExtractor()
    return np.stack([extractor.step(im) for im in images])


def cached_flow(recording: str | Path, cache_dir: str | Path) -> np.ndarray:
    """The flow of a recording's camera frames, computed once and kept in ``cache_dir``."""
    recording = Path(recording)
    path = Path(cache_dir) / f"{recording.name}.flow.npy"
    if path.is_file():
        return np.load(path)
    flow = flow_sequence(image for _, image in iter_images(recording))
    save_arrays_atomic(path, {"": flow})
    return flow
