"""The package's node base (ros/node.py): no per-endpoint QoS event handlers, and a
once-a-second check that still finds incompatible endpoints."""

from __future__ import annotations

import os
import time

import pytest
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.event_handler import EventHandler
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from ego_pose_ros.ros.node import PipelineNode
from processes import start, stop

RELIABLE = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
BEST_EFFORT = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)


@pytest.fixture
def contexts():
    """Two contexts on one private domain: ours, and another process's stand-in."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    made = []
    for _ in range(2):
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=17)
        made.append(ctx)
    yield made
    for ctx in made:
        rclpy.try_shutdown(context=ctx)


def _wait_for(done, timeout=10.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not done():
        time.sleep(0.05)
    return done()


def test_endpoints_carry_no_event_handlers_but_incompatible_ones_are_found(contexts):
    ours_ctx, other_ctx = contexts
    ours = PipelineNode("ours", context=ours_ctx)
    other = Node("other", context=other_ctx)
    try:
        ours.create_subscription(PoseStamped, "/qos_mismatch", lambda m: None, RELIABLE)
        fine = ours.create_subscription(PoseStamped, "/fine", lambda m: None, RELIABLE)
        ours.create_publisher(PoseStamped, "/type_mismatch", RELIABLE)
        assert not [w for w in ours.waitables if isinstance(w, EventHandler)]

        other.create_publisher(PoseStamped, "/qos_mismatch", BEST_EFFORT)  # cannot reach ours
        other.create_publisher(PoseStamped, "/fine", RELIABLE)
        other.create_subscription(String, "/type_mismatch", lambda m: None, RELIABLE)
        assert _wait_for(lambda: ours.count_publishers("/qos_mismatch") == 1
                         and ours.count_publishers("/fine") == 1
                         and ours.count_subscribers("/type_mismatch") == 1)
        assert _wait_for(lambda: fine.get_publisher_count() == 1)
        assert _wait_for(lambda: "other" in ours.get_node_names())
        ours.check_endpoints()
        assert set(ours.incompatible) == {("/qos_mismatch", "/other", "subscription"),
                                          ("/type_mismatch", "/other", "publisher")}
        assert "Best effort publisher and reliable subscription" in \
            ours.incompatible[("/qos_mismatch", "/other", "subscription")]
        assert "std_msgs/msg/String" in ours.incompatible[("/type_mismatch", "/other",
                                                           "publisher")]
        ours.check_endpoints()  # each is reported once
        assert len(ours.incompatible) == 2
    finally:
        ours.destroy_node()
        other.destroy_node()


def test_a_node_executable_keeps_its_parameter_services():
    """`ros2 param` still works on the nodes: their parameter services are rclpy's own."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=18)
    probe = rclpy.create_node("probe", context=ctx)
    proc = start("object_pose_node", 18)
    try:
        def services():
            if "object_pose_node" not in probe.get_node_names():
                return []
            return [s for s, _ in probe.get_service_names_and_types_by_node(
                "object_pose_node", "/")]

        assert _wait_for(lambda: "/object_pose_node/get_parameters" in services(), 60), \
            f"no parameter services: {services()}"
    finally:
        code, err = stop(proc)
        probe.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert code == 0, err
