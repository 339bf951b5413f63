"""The package as ROS 2 tools see it: package.xml, the ament index, colcon build."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def test_package_xml_is_format_3_with_its_dependencies():
    root = ET.parse(REPO / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == "ego_pose_ros"
    assert root.find("export/build_type").text == "ament_python"
    deps = {e.text for e in root.findall("exec_depend")}
    assert {"rclpy", "sensor_msgs", "geometry_msgs", "nav_msgs", "python3-numpy"} <= deps


def test_installed_into_the_ament_index():
    prefix = Path(sys.prefix)
    assert (prefix / "share/ament_index/resource_index/packages/ego_pose_ros").is_file()
    assert (prefix / "share/ego_pose_ros/package.xml").is_file()
    assert (prefix / "share/ego_pose_ros/config/retarget.yaml").is_file()
    from ament_index_python.packages import get_package_share_directory

    env_prefix = os.environ.get("AMENT_PREFIX_PATH", "")
    if str(prefix) not in env_prefix.split(os.pathsep):
        pytest.skip("AMENT_PREFIX_PATH does not name this venv (make test sets it)")
    assert Path(get_package_share_directory("ego_pose_ros")) == prefix / "share/ego_pose_ros"


def test_colcon_build_puts_executables_where_ros2_run_looks(tmp_path):
    colcon = Path(sys.executable).parent / "colcon"
    if not colcon.exists():
        pytest.skip("colcon is not installed in this environment (make test installs it)")
    src = tmp_path / "src" / "ego_pose_ros"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(
        ".venv", ".git", "build", "install", "log", "out", "*.egg-info", "__pycache__"))
    env = dict(os.environ, PATH=f"{colcon.parent}:{os.environ.get('PATH', '')}")
    out = subprocess.run(
        [str(colcon), "build", "--base-paths", "src", "--build-base", "build",
         "--install-base", "install"], cwd=tmp_path, capture_output=True, text=True,
        timeout=300, env=env)
    assert out.returncode == 0, out.stdout + out.stderr
    exe = tmp_path / "install/ego_pose_ros/lib/ego_pose_ros/ego_pose"
    assert exe.is_file() and os.access(exe, os.X_OK)
    site = next((tmp_path / "install/ego_pose_ros/lib").glob("python3*/site-packages"))
    assert (site / "ego_pose_ros/humanoid/assets/humanoid.xml").is_file()
    assert (site / "ego_pose_ros/data/cmu/07_12.bvh").is_file()
    run = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=60,
                         env=dict(env, PYTHONPATH=str(site)), cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "inspect-motion" in run.stdout


def test_every_shipped_checkpoint_has_a_model_card():
    """Each checkpoint under ego_pose_ros/checkpoints has a card beside it that says how it was
    made (the command, seed, data, hardware) and what it scores."""
    folder = REPO / "ego_pose_ros" / "checkpoints"
    checkpoints = sorted(folder.glob("*.pt"))
    assert checkpoints
    for ckpt in checkpoints:
        card = ckpt.with_suffix(".md")
        assert card.is_file(), f"{ckpt.name} has no model card {card.name}"
        text = card.read_text()
        for needed in ("## How it was made", "```bash", "seed", "Data:", "Hardware:",
                       "## Test metrics", f"--out ego_pose_ros/checkpoints/{ckpt.name}"):
            assert needed in text, f"{card.name} does not say {needed!r}"
        assert "| --- |" in text.split("## Test metrics", 1)[1], f"{card.name}: no metrics table"
