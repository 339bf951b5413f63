"""The package's node base (ros/node.py): no per-endpoint QoS event handlers, a once-a-second
check that still finds incompatible endpoints, and parameter services that can be left out."""

from __future__ import annotations

import os
import time

import pytest
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.event_handler import EventHandler
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from ego_pose_ros.ros.node import WITHOUT_SERVICES, PipelineNode
from graph import start, stop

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


def test_parameter_services_can_be_left_out(contexts):
    ctx = contexts[0]
    with_services = PipelineNode("with_services", context=ctx)
    without = PipelineNode("without", context=ctx, parameter_overrides=[
        Parameter("start_parameter_services", value=False),
        Parameter("start_type_description_service", value=False)])
    try:
        names = {s.srv_name for s in with_services.services}
        assert "with_services/get_parameters" in names
        assert "with_services/get_type_description" in names
        assert not list(without.services)
    finally:
        with_services.destroy_node()
        without.destroy_node()


def test_a_node_executable_started_as_ego_pose_run_does_has_no_services():
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=18)
    probe = rclpy.create_node("probe", context=ctx)
    procs = {"kinematic_node": start("kinematic_node", 18),
             "object_pose_node": start("object_pose_node", 18, *WITHOUT_SERVICES)}
    try:
        def services(name):
            if name not in probe.get_node_names():
                return None
            return [s for s, _ in probe.get_service_names_and_types_by_node(name, "/")]

        assert _wait_for(lambda: services("kinematic_node"), 60), "kinematic_node never came up"
        assert "/kinematic_node/get_parameters" in services("kinematic_node")
        assert _wait_for(lambda: "object_pose_node" in probe.get_node_names(), 60)
        time.sleep(1.0)  # services, had it any, are announced with the node
        assert services("object_pose_node") == []
    finally:
        codes = {n: stop(p) for n, p in procs.items()}
        probe.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert all(code == 0 for code, _ in codes.values()), codes
