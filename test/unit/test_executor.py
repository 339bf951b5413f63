"""PipelineExecutor (ros/spin.py): the short path keeps rclpy's executor semantics."""

from __future__ import annotations

import os
import threading
import time

import pytest
import rclpy
from rcl_interfaces.srv import GetParameters
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from std_msgs.msg import String

from ego_pose_ros.ros.node import PipelineNode
from ego_pose_ros.ros.spin import PipelineExecutor


@pytest.fixture
def ctx():
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=22)
    yield context
    rclpy.try_shutdown(context=context)


def _spin_until(executor, done, timeout=10.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not done():
        executor.spin_once(timeout_sec=0.05)
    return done()


def test_messages_timers_and_entities_added_while_spinning(ctx):
    node = PipelineNode("short_path", context=ctx, check_period_s=None)  # no timer of its own
    executor = PipelineExecutor(context=ctx)
    executor.add_node(node)
    got, ticks = [], []
    node.create_subscription(String, "/a", lambda m: got.append(("a", m.data)), 10)
    pub_a = node.create_publisher(String, "/a", 10)
    timer = node.create_timer(0.01, lambda: ticks.append(1))
    assert _spin_until(executor, lambda: pub_a.get_subscription_count() == 1)
    pub_a.publish(String(data="1"))
    assert _spin_until(executor, lambda: got and len(ticks) >= 3)
    assert executor._plan is not None and executor._plan.simple and not executor._general

    # a subscription created after spinning began is waited on too
    node.create_subscription(String, "/b", lambda m: got.append(("b", m.data)), 10)
    pub_b = node.create_publisher(String, "/b", 10)
    assert _spin_until(executor, lambda: pub_b.get_subscription_count() == 1)
    pub_b.publish(String(data="2"))
    assert _spin_until(executor, lambda: ("b", "2") in got)

    # one callback per spin_once, as rclpy's executor does: two ready messages, two calls
    node.destroy_timer(timer)
    time.sleep(0.2)
    _spin_until(executor, lambda: False, 0.3)  # settle what is in flight
    before = len(got)
    pub_a.publish(String(data="3"))
    pub_b.publish(String(data="4"))
    time.sleep(0.3)
    executor.spin_once(timeout_sec=1.0)
    assert len(got) == before + 1
    executor.spin_once(timeout_sec=1.0)
    assert len(got) == before + 2

    # a destroyed subscription is no longer called
    sub_b = [s for s in node.subscriptions if s.topic_name == "/b"][0]
    node.destroy_subscription(sub_b)
    _spin_until(executor, lambda: False, 0.3)
    pub_b.publish(String(data="5"))
    _spin_until(executor, lambda: False, 0.5)
    assert ("b", "5") not in got
    executor.shutdown()
    node.destroy_node()


def test_parameter_services_answer_on_the_short_path(ctx):
    node = PipelineNode("with_params", context=ctx)
    node.declare_parameter("flow_cell", 4)
    executor = PipelineExecutor(context=ctx)
    executor.add_node(node)
    other = rclpy.Context()
    rclpy.init(context=other, domain_id=22)
    asker = Node("asker", context=other)
    try:
        client = asker.create_client(GetParameters, "/with_params/get_parameters")
        asking = PipelineExecutor(context=other)
        asking.add_node(asker)  # a client: this one spins on rclpy's own loop
        assert _spin_until(executor, lambda: client.service_is_ready())
        future = client.call_async(GetParameters.Request(names=["flow_cell"]))
        deadline = time.monotonic() + 10
        while not future.done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
            asking.spin_once(timeout_sec=0.02)
        assert future.done() and future.result().values[0].integer_value == 4
        assert asking._general and not executor._general
    finally:
        asker.destroy_node()
        rclpy.try_shutdown(context=other)
        node.destroy_node()


def test_spin_ends_when_the_context_shuts_down(ctx):
    node = PipelineNode("stopping", context=ctx)
    executor = PipelineExecutor(context=ctx)
    executor.add_node(node)
    raised = []

    def spin():
        try:
            executor.spin()
        except ExternalShutdownException:
            raised.append(True)

    thread = threading.Thread(target=spin)
    thread.start()
    time.sleep(0.5)
    rclpy.try_shutdown(context=ctx)  # what SIGINT does
    thread.join(5.0)
    assert not thread.is_alive()
    node.destroy_node()
