"""PoseBuffer: exact stamps, interpolation between samples, refusal outside coverage."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ego_pose_ros.ros.sync import PoseBuffer


def quat(deg: float) -> np.ndarray:
    x, y, z, w = Rotation.from_euler("z", deg, degrees=True).as_quat()
    return np.array([w, x, y, z])


def test_exact_interpolated_and_uncovered_stamps():
    buf = PoseBuffer()
    assert buf.at(0, 10) is None
    assert buf.add(100, [0, 0, 0], quat(0)) and buf.add(200, [1, 0, 0], quat(90))
    assert not buf.add(200, [9, 9, 9], quat(0))  # duplicate stamp refused
    assert not buf.add(150, [9, 9, 9], quat(0))  # out of order refused
    p, q = buf.at(200, 10)
    np.testing.assert_allclose(p, [1, 0, 0])
    p, q = buf.at(125, 100)
    np.testing.assert_allclose(p, [0.25, 0, 0])
    np.testing.assert_allclose(np.abs(q @ quat(22.5)), 1.0, atol=1e-12)  # slerp, not lerp
    assert buf.at(150, 40) is None  # the samples are too far apart for this gap
    assert buf.at(99, 1000) is None and buf.at(201, 1000) is None  # not covered


def test_capacity_bounds_memory():
    buf = PoseBuffer(capacity=3)
    for k in range(10):
        buf.add(k, [k, 0, 0], quat(0))
    assert len(buf) == 3 and buf.at(5, 1) is None and buf.at(8, 1)[0][0] == pytest.approx(8)
