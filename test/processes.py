"""Starting node executables as `ros2 run` would, on a private domain, and stopping them.

Where `ros2` is on PATH (a ROS 2 install, or ros2cli installed from its sources), nodes are
started with `ros2 run ego_pose_ros <name>` itself; otherwise the executable it would start,
<prefix>/lib/ego_pose_ros/<name>, is started directly. Each runs in its own process group,
and SIGINT goes to the group (ros2 run does not forward signals to the node). The tests' own
pipes, where `ego_pose run` (ego_pose_ros/launcher.py, the same environment) logs to files.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

from ego_pose_ros.launcher import node_env

LIB = Path(sys.prefix) / "lib" / "ego_pose_ros"


def start(name: str, domain: int, *ros_args: str) -> subprocess.Popen:
    """The executable `ros2 run ego_pose_ros <name>` starts, in its own process group."""
    ros2 = shutil.which("ros2", path=node_env(domain)["PATH"])
    exe = [ros2, "run", "ego_pose_ros", name] if ros2 else [str(LIB / name)]
    args = exe + (["--ros-args", *ros_args] if ros_args else [])
    return subprocess.Popen(args, env=node_env(domain), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def stop(proc: subprocess.Popen, timeout: float = 20.0) -> tuple[int, str]:
    """SIGINT to the process group, then wait; SIGKILL if it does not end in time."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate()
        err += "\n[killed: did not stop on SIGINT]"
    return proc.returncode, err


def wait_exit(proc: subprocess.Popen, timeout: float) -> tuple[int, str]:
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        return stop(proc)
    return proc.returncode, err


def spin_until(executor, done, timeout: float, what: str) -> None:
    """Spin until ``done()`` or fail naming what never arrived."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if done():
            return
        executor.spin_once(timeout_sec=0.05)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


class Listener:
    """A node in the test process, on its own domain: subscribe, spin, and shut down.

        with Listener(domain) as listener:
            listener.subscribe(PoseStamped, "/gt/root", got.append, qos.RELIABLE)
            listener.spin_until(lambda: ..., 30, "what never arrived")
    """

    def __init__(self, domain: int):
        import rclpy

        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("listener", context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def subscribe(self, msg_type, topic: str, callback, qos_profile) -> None:
        self.node.create_subscription(msg_type, topic, callback, qos_profile)

    def spin_until(self, done, timeout: float, what: str) -> None:
        spin_until(self.executor, done, timeout, what)

    def drain(self, done, seconds: float = 2.0) -> None:
        """Spin up to ``seconds`` for what is still in flight, until ``done()``."""
        end = time.monotonic() + seconds
        while time.monotonic() < end and not done():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> "Listener":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def leftover_nodes() -> list[str]:
    """The package's node processes still running (none should be, after a run)."""
    out = subprocess.run(["pgrep", "-af", "lib/ego_pose_ros/"], capture_output=True, text=True)
    return [line for line in out.stdout.splitlines() if "pgrep" not in line]
