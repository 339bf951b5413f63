"""Run-time parameter changes (ros/params.py): the nodes read their parameters when they
start, so `ros2 param set` is refused with a reason and the value the node runs with stays."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import rclpy
from rclpy.parameter import Parameter

from ego_pose_ros.nodes import physics_policy
from ego_pose_ros.ros.params import declare
from processes import Listener, start, stop

CONFIG = Path(__file__).resolve().parents[2] / "config"


@pytest.fixture
def node():
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=18)
    n = rclpy.create_node("physics_policy_node", context=ctx)
    yield n
    n.destroy_node()
    rclpy.try_shutdown(context=ctx)


def test_a_run_time_change_is_refused_with_a_reason_and_the_value_stays(node, tmp_path):
    params = declare(node, physics_policy.Params)
    assert params.mode == "policy"

    def refused(name, value, *expected):
        result, = node.set_parameters([Parameter(name, value=value)])
        assert not result.successful, (name, value)
        for text in expected:
            assert text in result.reason, result.reason
        assert node.get_parameter(name).value == getattr(params, name)

    refused("mode", "nonsense", "mode must be one of", "found 'nonsense'",
            "keeps mode = 'policy'")
    refused("checkpoint", str(tmp_path / "missing.pt"), "no such policy checkpoint",
            "keeps checkpoint = ''")
    refused("mode", "zero_residual", "mode is read when the node starts",
            "-p mode:=zero_residual")
    result, = node.set_parameters([Parameter("mode", value=3)])  # rclpy: the type is fixed
    assert not result.successful and node.get_parameter("mode").value == "policy"
    # rclpy's own parameters are rclpy's
    result, = node.set_parameters([Parameter("use_sim_time", value=True)])
    assert result.successful


def _call(listener, client, request, what: str, tries: int = 6, each_s: float = 5.0):
    """A service call, sent again while no answer comes: a request sent as soon as the client
    sees the service can be lost before the server has matched the client's endpoints (the
    suite saw one such call go unanswered for 30 s). Both calls here are idempotent."""
    for k in range(tries):
        future = client.call_async(request)
        try:
            listener.spin_until(future.done, each_s, what)
            return future
        except AssertionError:
            client.remove_pending_request(future)
            if k == tries - 1:
                raise


def test_a_running_node_refuses_ros2_param_set(tmp_path):
    """What `ros2 param set /physics_policy_node mode nonsense` sends: the node answers
    with the reason, keeps running and keeps its mode."""
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    domain = 70
    with Listener(domain) as listener:
        proc = start("physics_policy_node", domain, "--params-file",
                     str(CONFIG / "physics_policy_node.yaml"), "-p", "mode:=zero_residual")
        try:
            set_client = listener.node.create_client(SetParameters,
                                                     "/physics_policy_node/set_parameters")
            get_client = listener.node.create_client(GetParameters,
                                                     "/physics_policy_node/get_parameters")
            listener.spin_until(lambda: set_client.service_is_ready()
                                and get_client.service_is_ready()
                                or proc.poll() is not None, 90, "the node's parameter services")
            assert proc.poll() is None
            request = SetParameters.Request(parameters=[ParameterMsg(
                name="mode", value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                  string_value="nonsense"))])
            future = _call(listener, set_client, request, "the set_parameters answer")
            result, = future.result().results
            assert not result.successful
            assert "mode must be one of" in result.reason and "'nonsense'" in result.reason
            future = _call(listener, get_client, GetParameters.Request(names=["mode"]),
                           "the get_parameters answer")
            assert future.result().values[0].string_value == "zero_residual"
            assert proc.poll() is None
        finally:
            code, err = stop(proc)
    assert code == 0, err
