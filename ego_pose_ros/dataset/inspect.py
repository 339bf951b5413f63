"""`ego_pose inspect-recording`: what a recording holds, and a look at its camera frames."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import cv2
import numpy as np

from ego_pose_ros import recording as rec
from ego_pose_ros.scene.objects import ARUCO_DICTIONARY


def detect_markers(rgb: np.ndarray) -> tuple[list, list[int]]:
    """ArUco corners and ids found in an RGB image (OpenCV's detector, default settings)."""
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(ARUCO_DICTIONARY),
                                       cv2.aruco.DetectorParameters())
    corners, ids, _ = detector.detectMarkers(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))
    return list(corners), ([] if ids is None else [int(i) for i in ids.ravel()])


def inspect_recording(path: str | Path, frames: list[int] | None = None,
                      png_dir: str | Path | None = None) -> dict:
    """Topic counts, the take info, markers seen per frame; PNGs of ``frames`` (with the
    detected markers outlined) written to ``png_dir``."""
    path = Path(path)
    types = rec.list_topics(path)
    counts: Counter = Counter()
    info: dict = {}
    markers: dict[int, list[int]] = {}
    pngs = []
    index = 0
    wanted = set(frames or [])
    if png_dir is not None:
        Path(png_dir).mkdir(parents=True, exist_ok=True)
    for topic, stamp, value in rec.iter_messages(path):
        counts[topic] += 1
        if topic == rec.TAKE_INFO:
            info = value
        elif topic in (rec.IMAGE, rec.IMAGE_COMPRESSED):
            corners, ids = detect_markers(value)
            if ids:
                markers[index] = ids
            if index in wanted and png_dir is not None:
                bgr = np.ascontiguousarray(value[:, :, ::-1])
                if ids:
                    cv2.aruco.drawDetectedMarkers(bgr, corners, np.array(ids)[:, None])
                out = Path(png_dir) / f"{path.name}_frame{index:04d}.png"
                cv2.imwrite(str(out), bgr)
                pngs.append(str(out))
            index += 1
    seen = Counter(i for ids in markers.values() for i in ids)
    return {
        "path": str(path), "frames": index, "action": info.get("action"),
        "subject": info.get("subject"), "objects": [o["name"] for o in info.get("objects", [])],
        "synthetic_ranges": info.get("synthetic_ranges"),
        "topics": {t: {"type": types[t], "count": counts[t]} for t in sorted(types)},
        "frames_with_markers": len(markers),
        "marker_detections": {str(k): v for k, v in sorted(seen.items())},
        "pngs": pngs,
    }
