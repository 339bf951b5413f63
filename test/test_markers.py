"""Object poses from ArUco markers in the shipped sample recordings, against the truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ego_pose_ros.ros.recording import read_recording
from ego_pose_ros.scene.markers import MarkerModel, MarkerPoseEstimator, ObjectTracker

SAMPLES = Path(__file__).resolve().parents[1] / "bags" / "samples"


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
