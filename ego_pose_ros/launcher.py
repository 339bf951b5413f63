"""Node executables as child processes: where `ros2 run` finds each one, a private ROS
domain per run, each child in its own process group (so SIGINT reaches the node and nothing
outlives the run), always stopped and reaped (`ego_pose run`, the soak, the tests)."""

from __future__ import annotations

import itertools
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

from ego_pose_ros.graph import ESTIMATOR as NODES


class RunError(RuntimeError):
    pass


_RUNS = itertools.count()
DOMAINS = range(60, 102)  # ROS 2 domain ids up to 101 keep clear of ephemeral ports


def next_domain() -> int:
    """A domain id for the next run: never the same twice in a row from one process, so
    that a new graph never sees the last one's departed participants (DDS keeps them in
    its discovery data for a while)."""
    return DOMAINS[(os.getpid() + 7 * next(_RUNS)) % len(DOMAINS)]


def node_env(domain: int) -> dict:
    """A child node's environment: the domain, discovery kept on this machine, unbuffered
    output, and this interpreter's scripts first on PATH."""
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                PYTHONUNBUFFERED="1",
                PATH=f"{Path(sys.executable).parent}:{os.environ.get('PATH', '')}")


def executable(name: str) -> str:
    """Where `ros2 run ego_pose_ros <name>` finds it, else the console script on PATH."""
    lib = Path(sys.prefix) / "lib" / "ego_pose_ros" / name
    if lib.is_file():
        return str(lib)
    found = shutil.which(name)
    if not found:
        raise RunError(f"cannot find the executable {name!r}: is the package installed?")
    return found


class Graph:
    """Child processes in their own process groups, always stopped and reaped."""

    def __init__(self, domain: int, log_dir: Path, namespace: str = "/"):
        self.namespace = namespace
        self.env = node_env(domain)
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs = {}

    def cpu_seconds(self, names: list[str] | None = None) -> dict[str, float]:
        """CPU time (user + system, s) each running child has used so far (Linux /proc)."""
        tick = os.sysconf("SC_CLK_TCK")
        out = {}
        for name, proc in self.procs.items():
            if names is not None and name not in names:
                continue
            try:
                fields = Path(f"/proc/{proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
            except (OSError, IndexError):
                continue  # gone, or not Linux
            out[name] = (int(fields[11]) + int(fields[12])) / tick
        return out

    def start(self, name: str, *params: str) -> subprocess.Popen:
        log = open(self.log_dir / f"{name}.log", "w")
        self.logs[name] = log
        if self.namespace not in ("", "/"):
            params = (*params, "-r", f"__ns:={self.namespace}")
        args = [executable(name)] + (["--ros-args", *params] if params else [])
        proc = subprocess.Popen(args, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        self.procs[name] = proc
        return proc

    def dead(self) -> list[str]:
        return [n for n, p in self.procs.items() if p.poll() is not None and n != "bag_player"]

    def stop(self, name: str, timeout: float = 15.0) -> int:
        proc = self.procs[name]
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        self.logs[name].close()
        return proc.returncode

    def stop_all(self) -> dict[str, int]:
        order = [n for n in ("bag_player", *NODES, "recorder") if n in self.procs]
        return {n: self.stop(n) for n in order}


def check_namespace(namespace: str | None) -> str:
    """'/' for none; else an absolute ROS namespace ('wearer1' -> '/wearer1')."""
    if not namespace or namespace == "/":
        return "/"
    ns = "/" + namespace.strip("/")
    parts = ns[1:].split("/")
    if not all(p and (p[0].isalpha() or p[0] == "_") and all(c.isalnum() or c == "_" for c in p)
               for p in parts):
        raise RunError(f"namespace must be ROS names separated by / (letters, digits, _; "
                       f"not starting with a digit), found {namespace!r}")
    return ns
