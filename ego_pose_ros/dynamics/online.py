"""Online adaptation, the node's side (physics_policy_node ``adapt: true``): the frames seen
so far, a worker process that fine-tunes a copy of the policy on them, and its new weights
taken between frames.

- :meth:`OnlineAdaptation.record` keeps each frame the node has stepped (a deque of the last
  ``window_s`` seconds; what the worker needs, no ground truth: dynamics/adaptation.py);
- a thread of this class hands the newest window to the worker (``every_s`` seconds of new
  frames at least, written to a temporary name and renamed), and loads each round's result
  into inference networks when the worker publishes it;
- :meth:`OnlineAdaptation.take` gives the node the newest loaded weights, which it swaps in
  before a control step (:meth:`PolicyRunner.use_weights`): an assignment, so the control
  step never waits on a load, a write or the worker.

The worker runs ``python -m ego_pose_ros.dynamics.adaptation`` (training code, which the node
does not import) at a lower CPU priority, and stops when :meth:`close` closes its standard
input (or the node dies). Its log is ``worker.log`` in the shared folder, whose last lines
:meth:`close` returns.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from ego_pose_ros.atomic import save_arrays_atomic
from ego_pose_ros.dynamics.policy import FPS, NumpyMLP, Normaliser, load, networks
from ego_pose_ros.dynamics.reward import MEASURED_LAMBDA_SCALE, confidence

# the worker's files (dynamics/adaptation.py)
WINDOW, ADAPTED, STATUS = "window.npz", "adapted.pt", "adapted.json"
WORKER = "ego_pose_ros.dynamics.adaptation"


@dataclass(frozen=True)
class AdaptSettings:
    window_s: float = 10.0
    """The sliding window: the last this many seconds of frames."""
    every_s: float = 2.0
    """A new window is handed over once this many seconds of new frames have come."""
    min_frames: int = 60
    """No window before this many frames."""
    config: str = ""
    """A fine-tuning YAML for each round (dynamics/finetune.py, FinetuneConfig); empty: the
    worker's ONLINE settings."""
    nice: int = 10
    """The worker's CPU priority offset."""

    def validate(self) -> str | None:
        if not self.window_s * FPS >= 2 or self.every_s <= 0 or self.min_frames < 2:
            return (f"expected window_s of 2 frames or more, every_s > 0 and min_frames >= 2, "
                    f"found {self.window_s}, {self.every_s}, {self.min_frames}")
        if self.config and not Path(self.config).is_file():
            return f"no such fine-tuning config: {self.config!r}"
        return None


@dataclass(frozen=True)
class Adapted:
    round: int
    mean: NumpyMLP
    norm: Normaliser
    status: dict


@dataclass
class Frame:
    stamp: int
    kin_qpos: np.ndarray
    kin_joint_vel: np.ndarray
    phi: np.ndarray
    camera: tuple[np.ndarray, np.ndarray]
    head_integrated: tuple[np.ndarray, np.ndarray]
    estimates: dict[str, np.ndarray]  # name -> (4,) position, yaw: the latest estimate


class OnlineAdaptation:
    def __init__(self, policy: str | Path, objects: list[dict],
                 settings: AdaptSettings = AdaptSettings(), log=print,
                 poll_s: float = 0.1):
        problem = settings.validate()
        if problem:
            raise ValueError(problem)
        self.policy, self.objects, self.settings, self.log = Path(policy), objects, settings, log
        self.folder = Path(tempfile.mkdtemp(prefix="ego_pose_adapt_"))
        self._log = open(self.folder / "worker.log", "ab")
        cmd = [sys.executable, "-m", WORKER, "--dir", str(self.folder), "--policy",
               str(self.policy), "--nice", str(settings.nice)]
        if settings.config:
            cmd += ["--config", str(Path(settings.config).resolve())]
        # one BLAS thread: the worker has one core at most beside the graph, and OpenBLAS's
        # own threads made its small matrix products four times slower under that load
        env = {**os.environ, **{k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                                 "MKL_NUM_THREADS")}}
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=self._log,
                                     stderr=subprocess.STDOUT, env=env)
        self.frames: deque[Frame] = deque(maxlen=max(2, int(round(settings.window_s * FPS))))
        self.lock = threading.Lock()
        self.recorded = self._handed_at = 0
        self.windows = 0  # handed over
        self.loaded = 0  # the last round loaded
        self.errors: list[str] = []
        self.latest: Adapted | None = None
        self.poll_s = poll_s
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._watch, name="adaptation", daemon=True)
        self.thread.start()

    # -- the control thread --------------------------------------------------------------
    def record(self, frame: Frame) -> None:
        with self.lock:
            self.frames.append(frame)
            self.recorded += 1

    def take(self, current: int) -> Adapted | None:
        """The newest loaded weights if they are newer than round ``current``."""
        latest = self.latest
        return latest if latest is not None and latest.round > current else None

    @property
    def status(self) -> dict:
        code = self.proc.poll()
        return {"adapt_windows": self.windows, "adapt_rounds": self.loaded,
                "adapt_errors": len(self.errors),
                "adapt_worker": "running" if code is None else f"exited {code}"}

    # -- the watcher thread --------------------------------------------------------------
    def _watch(self) -> None:
        while not self._stop.wait(self.poll_s):
            try:
                self._hand_over()
                self._load()
            except Exception as exc:  # a load or a write that failed: logged, tried again
                self.errors.append(str(exc))
                self.log(f"adaptation: {exc}")

    def _hand_over(self) -> None:
        s = self.settings
        with self.lock:
            due = (self.recorded - self._handed_at >= s.every_s * FPS
                   and len(self.frames) >= s.min_frames)
            frames = list(self.frames) if due else None
            if due:
                self._handed_at = self.recorded
        if frames is None or self.proc.poll() is not None:
            return
        save_arrays_atomic(self.folder / WINDOW, window_arrays(frames, self.objects))
        self.windows += 1

    def _load(self) -> None:
        path = self.folder / STATUS
        if not path.is_file():
            return
        status = json.loads(path.read_text())
        if status["round"] <= self.loaded:
            return
        self.loaded = status["round"]
        if "error" in status:
            self.errors.append(status["error"])
            self.log(f"adaptation round {status['round']} failed: {status['error']}")
            return
        mean, norm = networks(load(self.folder / ADAPTED))
        self.latest = Adapted(status["round"], mean, norm, status)

    def close(self, timeout: float = 10.0) -> str:
        """Stop the watcher and the worker, remove the shared folder; the worker log's last
        lines."""
        self._stop.set()
        self.thread.join(timeout)
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._log.close()
        tail = (self.folder / "worker.log").read_text(errors="replace").splitlines()[-20:]
        shutil.rmtree(self.folder, ignore_errors=True)
        return "\n".join(tail)


def window_arrays(frames: list[Frame], objects: list[dict]) -> dict:
    """A window's arrays as the worker reads them (dynamics/adaptation.py, window_target):
    one row per frame, each object's latest estimate (NaN before the first)."""
    names = [d["name"] for d in objects]
    arrays = {"stamps": np.array([f.stamp for f in frames], np.int64),
              "kin_qpos": np.stack([f.kin_qpos for f in frames]),
              "kin_joint_vel": np.stack([f.kin_joint_vel for f in frames]),
              "phi": np.stack([f.phi for f in frames]).astype(np.float32),
              "vio_position": np.stack([f.camera[0] for f in frames]),
              "vio_quat": np.stack([f.camera[1] for f in frames]),
              "head_integrated_position": np.stack([f.head_integrated[0] for f in frames]),
              "head_integrated_quat": np.stack([f.head_integrated[1] for f in frames]),
              "meta": np.array(json.dumps({"take_id": "online", "objects": objects}))}
    for n in names:
        arrays[f"track/{n}"] = np.stack([f.estimates.get(n, np.full(4, np.nan))
                                         for f in frames])
    return arrays


def frame_velocity(pose: tuple, previous: tuple, fps: float = FPS) -> np.ndarray:
    """A camera's linear velocity (m/s, in its own frame at ``pose``: position, quaternion
    w x y z) by the backward difference from the previous frame's ``(position, quat)``."""
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.asarray(pose[1], float))
    return R.reshape(3, 3).T @ ((np.asarray(pose[0], float) - np.asarray(previous[0])) * fps)


class Confidence:
    """lambda_t of each frame (physics_policy_node's /ego/pose/confidence): the head camera
    velocity (its own frame, backward differences) of the regressor's integrated pose
    against VIO's, from consecutive frames; none for a frame after a gap."""

    def __init__(self, scale: float = MEASURED_LAMBDA_SCALE):
        self.scale = scale
        self.last: tuple | None = None  # (stamp, VIO camera pose, integrated camera pose)

    def update(self, stamp: int, camera: tuple | None, integrated: tuple
               ) -> tuple[float, float] | None:
        """(lambda_t, gap (m/s)^2) of this frame, or None (no VIO pose, or no frame before
        it within 1.5 frame periods)."""
        previous = self.last
        self.last = None if camera is None else (stamp, camera, integrated)
        if camera is None or previous is None or stamp - previous[0] > 1.5e9 / FPS:
            return None
        gap = float(np.sum((frame_velocity(camera, previous[1])
                            - frame_velocity(integrated, previous[2])) ** 2))
        return float(confidence(gap, self.scale)), gap


class Pairing:
    """Stepped frames meet their integrated head poses, which may come before or after them
    (each stream in stamp order)."""

    def __init__(self, pending: int):
        self.pending = pending

    def ready(self, awaiting: dict[int, tuple], integrated: dict[int, tuple]) -> list[tuple]:
        """(stamp, frame, integrated pose) of each awaiting frame whose pose has come, in
        stamp order, both taken out; a frame older than the newest pose without its own
        (lost) is dropped, and so is a pose older than every frame still to come."""
        out = []
        newest = max(integrated, default=None)
        for s in sorted(awaiting):
            if s in integrated:
                out.append((s, awaiting.pop(s), integrated.pop(s)))
            elif newest is not None and s < newest or len(awaiting) > self.pending:
                del awaiting[s]
        if out:
            for h in [h for h in integrated if h < out[-1][0]]:
                del integrated[h]
        return out
