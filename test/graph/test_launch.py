"""launch/estimator.launch.py and `ego_pose run` start the same graph (ego_pose_ros/graph.py).

There are no PyPI wheels of ros2/launch and launch_ros, so the launch file runs here against
minimal stand-ins of the four names it uses, which record what it asks launch_ros for; the
README says how the real `ros2 launch` was checked."""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import pytest

from ego_pose_ros import graph as G
from ego_pose_ros.evaluation import run as R

ROOT = Path(__file__).resolve().parents[2]
LAUNCH = ROOT / "launch" / "estimator.launch.py"
SAMPLE = ROOT / "bags" / "samples" / "take_0000"


class _Recorded:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _Configuration:
    def __init__(self, name):
        self.name = name

    def perform(self, context):
        return context[self.name]


@pytest.fixture
def launch_file(monkeypatch):
    stand_ins = {
        "launch": {"LaunchDescription": _Recorded},
        "launch.actions": {"DeclareLaunchArgument": _Recorded, "OpaqueFunction": _Recorded},
        "launch.substitutions": {"LaunchConfiguration": _Configuration},
        "launch_ros": {},
        "launch_ros.actions": {"Node": _Recorded},
    }
    for name, attrs in stand_ins.items():
        module = types.ModuleType(name)
        for k, v in attrs.items():
            setattr(module, k, v)
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location("estimator_launch", LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def launched(module, **args) -> list[dict]:
    description = module.generate_launch_description()
    actions = description.args[0]
    declared = {a.args[0]: a.kwargs["default_value"] for a in actions[:-1]}
    assert set(declared) == {"bag", "namespace", "policy", "rate", "record", "objects",
                             "adapt", "passes"}
    context = {**declared, **args}
    return [n.kwargs for n in actions[-1].kwargs["function"](context)]


def started_by_run(monkeypatch, tmp_path, **kwargs) -> list[tuple[str, list[str]]]:
    """What run_graph starts, in order, with a graph that records instead of starting."""
    calls = []

    class Graph:
        def __init__(self, domain, log_dir, namespace="/"):
            self.namespace = namespace

        def start(self, name, *params):
            if self.namespace != "/":
                params = (*params, "-r", f"__ns:={self.namespace}")
            calls.append((name, list(params)))
            return types.SimpleNamespace(poll=lambda: 0)

        cpu_seconds = lambda self, names=None: {}  # noqa: E731
        dead = lambda self: []  # noqa: E731
        stop_all = lambda self: {}  # noqa: E731

    class Watch:
        outputs, diagnostics = {}, {}

        def __init__(self, *args):
            pass

        wait_for = lambda self, *a, **k: []  # noqa: E731
        spin = close = lambda self, *a: None  # noqa: E731
        latencies_ms = lambda self: []  # noqa: E731

    monkeypatch.setattr(R, "Graph", Graph)
    monkeypatch.setattr(R, "GraphWatch", Watch)
    with pytest.raises(R.RunError, match="wrote no estimate"):
        R.run_graph(SAMPLE, tmp_path, **kwargs)
    return calls


def as_args(node: dict) -> tuple[str, list[str]]:
    spec = G.NodeSpec(node["executable"], node["parameters"][0], tuple(node["remappings"]))
    args = spec.ros_args()
    if node["namespace"]:
        args += ["-r", f"__ns:={node['namespace']}"]
    return node["executable"], args


def test_the_launch_file_and_ego_pose_run_start_the_same_graph(launch_file, monkeypatch,
                                                                tmp_path):
    policy = ROOT / "ego_pose_ros" / "checkpoints" / "policy_ours.pt"
    record = tmp_path / "estimate"
    nodes = launched(launch_file, bag=str(SAMPLE), namespace="wearer1", policy=str(policy),
                     rate="0.0", record=str(record))
    run = started_by_run(monkeypatch, tmp_path, rate=0.0, policy=str(policy),
                         namespace="/wearer1")
    assert sorted(as_args(n) for n in nodes) == sorted(run)
    names = [n["executable"] for n in nodes]
    assert names == ["recorder", *G.ESTIMATOR, "bag_player"]
    assert all(n["package"] == "ego_pose_ros" and n["name"] == n["executable"] for n in nodes)
    player = nodes[-1]["parameters"][0]
    assert player["bag"] == str(SAMPLE) and player["pace_topic"] == G.PACE_TOPIC
    physics = nodes[4]["parameters"][0]
    assert physics["checkpoint"] == str(policy.resolve())


def test_without_a_bag_the_launch_file_starts_the_live_estimator(launch_file):
    nodes = launched(launch_file)
    assert [n["executable"] for n in nodes] == list(G.ESTIMATOR)
    assert all(n["namespace"] is None for n in nodes)
    camera = nodes[0]["parameters"][0]
    assert "reliable_input" not in camera  # a live camera's sensor-data QoS
