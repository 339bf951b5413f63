"""The rule of the house: only ego_pose_ros/ros/ and ego_pose_ros/nodes/ know ROS."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "ego_pose_ros"
ALLOWED = ("ros", "nodes")
ROS_MODULES = {
    "rclpy", "std_msgs", "sensor_msgs", "geometry_msgs", "nav_msgs", "visualization_msgs",
    "diagnostic_msgs", "rosgraph_msgs", "builtin_interfaces", "tf2_msgs", "tf2_ros",
    "rcl_interfaces", "std_srvs", "trajectory_msgs", "shape_msgs", "stereo_msgs",
    "action_msgs", "lifecycle_msgs", "unique_identifier_msgs", "rosidl_runtime_py",
    "message_filters", "cv_bridge", "rosbag2_py",
}


def ros_imports(source: str, filename: str = "<string>") -> list[str]:
    """Top-level module names of ROS packages imported anywhere in ``source``."""
    found = []
    for node in ast.walk(ast.parse(source, filename)):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        elif (isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "import_module"
              and node.args and isinstance(node.args[0], ast.Constant)):
            names = [str(node.args[0].value)]
        else:
            continue
        found += [n for n in names if n.split(".")[0] in ROS_MODULES]
    return found


def test_checker_finds_every_form_of_import():
    src = ("import rclpy\nfrom sensor_msgs.msg import Image\n"
           "def f():\n    import geometry_msgs.msg as g\n"
           "importlib.import_module('nav_msgs.msg')\nimport numpy\n")
    assert ros_imports(src) == ["rclpy", "sensor_msgs.msg", "geometry_msgs.msg", "nav_msgs.msg"]


def test_no_ros_imports_outside_ros_and_nodes():
    offenders = {}
    files = sorted(PACKAGE.rglob("*.py"))
    assert files, f"no Python files found under {PACKAGE}"
    for path in files:
        rel = path.relative_to(PACKAGE)
        if rel.parts[0] in ALLOWED:
            continue
        hits = ros_imports(path.read_text(), str(path))
        if hits:
            offenders[str(rel)] = hits
    assert not offenders, f"ROS imported outside ros/ and nodes/: {offenders}"
