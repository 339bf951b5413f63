"""Object poses from ArUco markers in the shipped sample recordings, against the truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ego_pose_ros.recording import read_recording
from ego_pose_ros.scene import markers
from ego_pose_ros.scene.markers import MarkerModel, MarkerPoseEstimator, ObjectTracker

SAMPLES = Path(__file__).resolve().parents[2] / "bags" / "samples"


@pytest.mark.parametrize("take,per_frame_m", [("take_0000", 0.1), ("take_0001", 0.1),
                                               ("take_0002", 0.3)])
def test_marker_poses_match_the_objects(take, per_frame_m):
    r = read_recording(SAMPLES / take)
    models = [MarkerModel.from_description(o) for o in r.info["objects"]]
    estimator, tracker = MarkerPoseEstimator(models), ObjectTracker(models)
    errors = []
    for t in range(len(r.image_stamps_ns)):
        found = estimator.object_poses(r.images[t], r.camera["K"], r.gt_head_position[t],
                                       r.gt_head_quat_wxyz[t])
        for name, (p, q) in found.items():
            errors.append(np.linalg.norm(p - r.objects[name]["position"][t]))
            tracker.update(name, p, q)
    assert len(errors) > 20
    assert np.median(errors) < per_frame_m
    for name in tracker._sum:  # averaged over the take, fixed objects settle
        p, q = tracker.pose(name)
        assert np.linalg.norm(p - r.objects[name]["position"][-1]) < 0.15, name
        assert abs(np.linalg.norm(q) - 1) < 1e-9 and q[1] == 0.0 and q[2] == 0.0  # upright
        assert p[2] == markers.FLOOR_Z == r.objects[name]["position"][-1][2]  # on the floor


def test_the_perimeter_bound_keeps_every_marker_the_default_detector_keeps():
    """The detector skips contours too short to become a kept marker: on every image of the
    samples it keeps the same markers, with the same corners to the bit, as OpenCV's default
    (minMarkerPerimeterRate 0.03) followed by the same size filter."""
    import cv2

    from ego_pose_ros.scene import markers

    checked = 0
    for take in ("take_0000", "take_0001", "take_0002"):
        r = read_recording(SAMPLES / take)
        models = [MarkerModel.from_description(o) for o in r.info["objects"]]
        fast = MarkerPoseEstimator(models)
        default = markers._detector()
        for rgb in r.images:
            got = fast.detect(rgb)
            corners, ids, _ = default.detectMarkers(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))
            want = {} if ids is None else {
                int(i): c.reshape(4, 2) for c, i in zip(corners, ids.ravel())
                if int(i) in fast.models and np.linalg.norm(c[0, 0] - c[0, 2])
                >= markers.MIN_DIAGONAL_PX}
            assert got.keys() == want.keys()
            for i in got:
                np.testing.assert_array_equal(got[i], want[i])
            checked += len(got)
    rate = fast.detector.getDetectorParameters().minMarkerPerimeterRate
    assert rate == pytest.approx(markers.MIN_DIAGONAL_PX / 160) and rate > 0.03
    assert checked > 100
