"""Message <-> numpy conversions (rclpy message classes), with seeded round trips."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import CompressedImage, Image, JointState

from ego_pose_ros.ros import convert as C

RNG = np.random.default_rng(0)


def roundtrip(msg):
    """Through the wire format, as between two nodes."""
    return deserialize_message(serialize_message(msg), type(msg))


def test_stamps_round_trip():
    for ns in (0, 1, 1_735_689_600_033_333_333):
        assert C.stamp_to_ns(C.ns_to_stamp(ns)) == ns
    with pytest.raises(C.ConversionError, match="non-negative"):
        C.ns_to_stamp(-1)


def test_rgb_images_round_trip_and_bgr_and_mono_decode():
    rgb = RNG.integers(0, 256, (12, 16, 3), dtype=np.uint8)
    msg = roundtrip(C.rgb_to_image(rgb, 5, "head_camera"))
    assert msg.encoding == "rgb8" and C.stamp_to_ns(msg.header.stamp) == 5
    np.testing.assert_array_equal(C.image_to_rgb(msg), rgb)
    bgr = Image(height=12, width=16, encoding="bgr8", step=48, data=rgb[:, :, ::-1].tobytes())
    np.testing.assert_array_equal(C.image_to_rgb(bgr), rgb)
    padded = Image(height=12, width=16, encoding="rgb8", step=52,
                   data=np.pad(rgb.reshape(12, 48), ((0, 0), (0, 4))).tobytes())
    np.testing.assert_array_equal(C.image_to_rgb(padded), rgb)
    mono = Image(height=12, width=16, encoding="mono8", step=16, data=rgb[:, :, 0].tobytes())
    assert C.image_to_rgb(mono).shape == (12, 16, 3)


def test_compressed_images_decode():
    rgb = RNG.integers(0, 256, (24, 32, 3), dtype=np.uint8)
    png = CompressedImage(format="png", data=cv2.imencode(".png", rgb[:, :, ::-1])[1].tobytes())
    np.testing.assert_array_equal(C.image_to_rgb(roundtrip(png)), rgb)
    with pytest.raises(C.ConversionError, match="found 3 bytes of format .jpeg. that are neither"):
        C.image_to_rgb(CompressedImage(format="jpeg", data=b"abc"))


def test_bad_images_are_refused():
    with pytest.raises(C.ConversionError, match=r"expected an image encoding in .* found '16UC1'"):
        C.image_to_rgb(Image(height=2, width=2, encoding="16UC1", step=4, data=bytes(8)))
    with pytest.raises(C.ConversionError, match="needs step >= 6 and 12 bytes"):
        C.image_to_rgb(Image(height=2, width=2, encoding="rgb8", step=6, data=bytes(5)))
    with pytest.raises(C.ConversionError, match="uint8"):
        C.rgb_to_image(np.zeros((2, 2, 3)), 0, "x")


def test_float_images_carry_flow_and_context():
    flow = RNG.normal(size=(30, 40, 2)).astype(np.float32)
    back = C.float_image_to_array(roundtrip(C.array_to_float_image(flow, 7, "head_camera")))
    np.testing.assert_array_equal(back, flow)
    phi = RNG.normal(size=(1, 128)).astype(np.float32)
    msg = C.array_to_float_image(phi, 7, "")
    assert msg.encoding == "32FC1"
    np.testing.assert_array_equal(C.float_image_to_array(msg), phi)
    with pytest.raises(C.ConversionError, match="expected a float image"):
        C.float_image_to_array(C.rgb_to_image(np.zeros((2, 2, 3), np.uint8), 0, ""))


def test_poses_and_joint_states_round_trip():
    pos, quat = RNG.normal(size=3), RNG.normal(size=4)
    quat /= np.linalg.norm(quat)
    msg = roundtrip(C.pose_stamped(pos, quat, 9, "world"))
    p, q = C.pose_to_arrays(msg.pose)
    np.testing.assert_allclose(p, pos)
    np.testing.assert_allclose(q, quat)  # w x y z survives the x y z w message order
    assert msg.pose.orientation.w == pytest.approx(quat[0])
    names = ("a", "b", "c")
    js = roundtrip(C.joint_state(names, [1.0, 2.0, 3.0], [4.0, 5.0, 6.0], 9))
    pos2, vel2 = C.joint_state_to_arrays(js, ("c", "a"))
    np.testing.assert_array_equal(pos2, [3.0, 1.0])
    np.testing.assert_array_equal(vel2, [6.0, 4.0])
    with pytest.raises(C.ConversionError, match="lacks 1 joints"):
        C.joint_state_to_arrays(js, ("a", "z"))
    nan = JointState(name=["a"], position=[float("nan")])
    with pytest.raises(C.ConversionError, match="NaN or inf"):
        C.joint_state_to_arrays(nan, ("a",))


def test_odometry_with_nan_is_refused():
    from nav_msgs.msg import Odometry

    odom = Odometry()
    odom.pose.pose.orientation.w = 1.0
    odom.twist.twist.linear.x = 0.5
    out = C.odometry_to_arrays(roundtrip(odom))
    assert out["linear_velocity"][0] == 0.5
    odom.pose.pose.position.y = float("inf")
    with pytest.raises(C.ConversionError, match="position holds NaN or inf"):
        C.odometry_to_arrays(odom)
