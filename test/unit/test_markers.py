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
        found = estimator.sightings(r.images[t], r.camera["K"], r.gt_head_position[t],
                                    r.gt_head_quat_wxyz[t])
        for name, seen in found.items():
            errors.append(np.linalg.norm(seen.position - r.objects[name]["position"][t]))
            assert seen.quat_wxyz[1] == seen.quat_wxyz[2] == 0.0  # upright
            assert 0.2 < seen.range_m < 10.0
            tracker.update(name, seen.position, seen.quat_wxyz, seen.range_m)
    assert len(errors) > 20
    assert np.median(errors) < per_frame_m
    for name in tracker.names:  # the nearest sighting of a fixed object settles it
        p, q = tracker.pose(name)
        assert np.linalg.norm(p - r.objects[name]["position"][-1]) < 0.15, name
        assert abs(np.linalg.norm(q) - 1) < 1e-9 and q[1] == 0.0 and q[2] == 0.0  # upright
        assert p[2] == markers.FLOOR_Z == r.objects[name]["position"][-1][2]  # on the floor


def _sighting(x: float, yaw: float, range_m: float) -> markers.Sighting:
    return markers.Sighting(np.array([x, 0.0, 0.4]),
                            np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]), range_m)


def test_a_fixed_object_keeps_its_nearest_sighting_and_a_movable_one_its_latest():
    chair = MarkerModel("chair", 1, 0.2, np.eye(3), np.zeros(3))
    box = MarkerModel("box", 2, 0.2, np.eye(3), np.zeros(3), movable=True)
    tracker = ObjectTracker([chair, box])
    for name in ("chair", "box"):
        for x, yaw, rng in ((1.0, 0.1, 2.0), (1.2, 0.3, 0.8), (1.5, 0.5, 1.5)):
            s = _sighting(x, yaw, rng)
            p, q = tracker.update(name, s.position, s.quat_wxyz, s.range_m)
        assert p[2] == markers.FLOOR_Z
    p, q = tracker.pose("chair")  # the 0.8 m sighting, not a later or an average one
    np.testing.assert_allclose(p, [1.2, 0.0, markers.FLOOR_Z])
    np.testing.assert_allclose(q, [np.cos(0.15), 0.0, 0.0, np.sin(0.15)])
    np.testing.assert_allclose(tracker.pose("box")[0], [1.5, 0.0, markers.FLOOR_Z])
    assert sorted(tracker.names) == ["box", "chair"]
    with pytest.raises(ValueError, match="expected a sighting's marker range"):
        tracker.update("chair", np.zeros(3), np.array([1.0, 0, 0, 0]), float("nan"))


def test_a_sighting_places_the_object_through_its_marker_heading_alone():
    """A marker 0.5 m above and 0.3 m behind the object's origin, seen tilted by 10 deg: the
    upright placement keeps the origin where it is; the whole orientation would move it."""
    from scipy.spatial.transform import Rotation

    R_true = Rotation.from_euler("z", 0.7).as_matrix()
    tilt = Rotation.from_euler("y", np.radians(10)).as_matrix()
    R_seen = R_true @ tilt
    np.testing.assert_allclose(markers.upright(R_seen), R_true, atol=1e-12)
    offset = np.array([-0.3, 0.0, 0.5])
    origin = np.array([2.0, 1.0, 0.0])
    marker = origin + R_true @ offset
    assert np.linalg.norm(marker - markers.upright(R_seen) @ offset - origin) < 1e-12
    assert np.linalg.norm(marker - R_seen @ offset - origin) > 0.05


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
