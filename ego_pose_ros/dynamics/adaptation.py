"""The online adaptation worker: test-time fine-tuning on a sliding window of the frames the
estimator has seen, in its own process beside physics_policy_node (``adapt: true``;
dynamics/online.py is the node's side).

    python -m ego_pose_ros.dynamics.adaptation --dir DIR --policy CKPT [--config YAML]

Rounds, as long as the node runs: take the newest window the node has written
(DIR/window.npz, renamed to DIR/taken.npz so that the node writes the next one), fine-tune
on it (dynamics/finetune.py: the reward against VIO, no ground truth) from the previous
round's weights (the first from CKPT; r_a's prior is CKPT throughout), and publish the
result atomically: DIR/adapted.pt, then DIR/adapted.json (the round, the window's frames
and stamps, the round's seconds, samples and reward). The worker lowers its own CPU
priority (``--nice``) so that the graph's control steps come first, and exits when the
node closes its standard input (or dies), or when DIR is removed.

A window holds, per frame, what the node received: the kinematic target (placed on VIO),
its hinge velocities and visual context, the VIO camera pose, the head camera of the
regressor's integrated pose (lambda_t's velocity gap), and each object's latest estimate.
VIO's velocity is the central difference of its poses (offline fine-tuning reads the
recording's odometry twist).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import select
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

from ego_pose_ros.atomic import write_text_atomic
from ego_pose_ros.dynamics import finetune as ft
from ego_pose_ros.dynamics import reward as rw
from ego_pose_ros.dynamics.reference import FPS, ground_truth_arrays
from ego_pose_ros.dynamics.targets import RecordingTarget
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model

WINDOW, TAKEN, ADAPTED, STATUS = "window.npz", "taken.npz", "adapted.pt", "adapted.json"
WINDOW_KEYS = ("stamps", "kin_qpos", "kin_joint_vel", "phi", "vio_position", "vio_quat",
               "head_integrated_position", "head_integrated_quat")

# One round: 4 PPO iterations of 1,024 samples in 2-second windows, in this process (one
# core), at most 20 s; the first round warms the critic up on the new reward for 2 of them.
ONLINE_PPO = dataclasses.replace(ft.FINETUNE_PPO, workers=0, threads=1, envs_per_worker=8,
                                 samples_per_iter=1024, iterations=4, max_minutes=20 / 60,
                                 plateau_iters=0, checkpoint_every=1000)
ONLINE = ft.FinetuneConfig(ppo=ONLINE_PPO)


def quat_matrices(quat_wxyz: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotation matrices of (T, 4) quaternions w x y z."""
    out = np.empty((len(quat_wxyz), 9))
    for m, q in zip(out, np.asarray(quat_wxyz, float)):
        mujoco.mju_quat2Mat(m, q / np.linalg.norm(q))
    return out.reshape(-1, 3, 3)


def window_target(arrays: dict, meta: dict, model, layout: JointLayout) -> RecordingTarget:
    """The fine-tuning target of a window the node wrote (see the module docstring)."""
    missing = [k for k in WINDOW_KEYS if k not in arrays]
    if missing:
        raise ValueError(f"a window needs the arrays {WINDOW_KEYS}, missing {missing}")
    T = len(arrays["stamps"])
    if T < 2 or any(len(arrays[k]) != T for k in WINDOW_KEYS):
        raise ValueError(f"a window needs at least 2 frames and {T} rows in every array, "
                         f"found {({k: len(arrays[k]) for k in WINDOW_KEYS})}")
    kin_qpos = layout.check_qpos(arrays["kin_qpos"])
    kin_local, _ = ground_truth_arrays(model, layout, kin_qpos)
    vio_pos = np.asarray(arrays["vio_position"], float)
    vio_v = rw.camera_velocity(vio_pos, quat_matrices(arrays["vio_quat"]), FPS)
    gap = rw.velocity_gap(arrays["head_integrated_position"],
                          quat_matrices(arrays["head_integrated_quat"]), vio_v, FPS)
    tracks = {k.split("/", 1)[1]: np.asarray(v, float) for k, v in arrays.items()
              if k.startswith("track/")}
    return RecordingTarget(meta.get("take_id", "online"), list(meta.get("objects", [])),
                           tracks, kin_qpos, np.asarray(arrays["kin_joint_vel"], float),
                           np.asarray(arrays["phi"], np.float32), kin_local, vio_pos,
                           np.asarray(arrays["vio_quat"], float), vio_v, gap)


def read_window(path: Path) -> tuple[dict, dict]:
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k != "meta"}
        meta = json.loads(str(z["meta"])) if "meta" in z.files else {}
    return arrays, meta


def adapt_round(folder: Path, policy: Path, config: ft.FinetuneConfig, k: int, model,
                layout: JointLayout, log=print) -> dict | None:
    """One round on the newest window, if the node has written one; its status."""
    window = folder / WINDOW
    try:
        os.replace(window, folder / TAKEN)
    except FileNotFoundError:
        return None
    arrays, meta = read_window(folder / TAKEN)
    target = window_target(arrays, meta, model, layout)
    previous = folder / ADAPTED
    start = previous if previous.is_file() else None
    cfg = config if start is None else dataclasses.replace(
        config, ppo=dataclasses.replace(config.ppo, value_warmup_iters=0))
    t0 = time.monotonic()
    work = folder / "round.pt"
    summary = ft.finetune(f"online window {k}", policy, work, cfg, log=lambda *_: None,
                          target=target, start=start)
    os.replace(work, previous)
    history = json.loads(Path(str(work.with_suffix("")) + ".train.json").read_text())["history"]
    status = {"round": k, "frames": target.num_frames,
              "first_stamp": int(arrays["stamps"][0]), "last_stamp": int(arrays["stamps"][-1]),
              "seconds": round(time.monotonic() - t0, 2), "iterations": summary["iterations"],
              "samples": int(sum(h["samples"] for h in history)),
              "reward_first": history[0]["reward"] if history else None,
              "reward_last": history[-1]["reward"] if history else None,
              "head_error_m_last": history[-1].get("head_error_m") if history else None,
              "mean_lambda": summary["mean_lambda"],
              # False: the round failed the check against VIO and kept the weights in use
              "accepted": (summary["vio_check"] or {}).get("accepted")}
    write_text_atomic(folder / STATUS, json.dumps(status))
    log(f"round {k}: {status['frames']} frames, {status['iterations']} iterations in "
        f"{status['seconds']} s, reward {status['reward_first']} -> {status['reward_last']}",
        flush=True)
    return status


def _stdin_closed(timeout: float) -> bool:
    """Wait up to ``timeout`` s on standard input; True when the node has closed it."""
    try:
        ready, _, _ = select.select([sys.stdin], [], [], timeout)
    except (ValueError, OSError):
        return True
    return bool(ready) and not sys.stdin.buffer.read1(1)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dir", required=True, help="the folder shared with the node")
    ap.add_argument("--policy", required=True, help="the policy the node started with")
    ap.add_argument("--config", default="",
                    help="FinetuneConfig YAML of each round (default: ONLINE)")
    ap.add_argument("--nice", type=int, default=10, help="CPU priority offset (os.nice)")
    args = ap.parse_args(argv)
    folder, policy = Path(args.dir), Path(args.policy)
    config = ft.FinetuneConfig.from_yaml(args.config) if args.config else ONLINE
    os.nice(max(args.nice, 0))
    model = load_model()
    layout = JointLayout.from_model(model)
    try:
        _rounds(folder, policy, config, model, layout)
    except KeyboardInterrupt:  # the graph's Ctrl-C reaches the node's process group
        pass
    return 0


def _rounds(folder: Path, policy: Path, config: ft.FinetuneConfig, model, layout) -> None:
    """Round after round until the node closes standard input, dies, or removes ``folder``."""
    k, parent = 0, os.getppid()
    while folder.is_dir() and os.getppid() == parent and not _stdin_closed(0.1):
        try:
            done = adapt_round(folder, policy, config, k + 1, model, layout)
        except Exception as exc:  # a window it cannot use (or read): say so, go on
            print(f"round {k + 1} failed: {exc}", file=sys.stderr, flush=True)
            done = {"round": k + 1, "error": str(exc)}
            if folder.is_dir():
                write_text_atomic(folder / STATUS, json.dumps(done))
        if done is not None:
            k += 1


if __name__ == "__main__":
    sys.exit(main())
