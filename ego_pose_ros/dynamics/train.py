"""`ego_pose train-policy`: the physics policy trained over a data set's takes (the
imitation stage, DESIGN.md section 1, stage 2) with the PPO of dynamics/ppo.py: each take's
reference (dynamics/reference.py), the EgoPose baseline's a_ref, and a start from another
run's networks (``--init-from``)."""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import numpy as np

from ego_pose_ros.dynamics import policy as pol
from ego_pose_ros.dynamics.ppo import PPOConfig, train_ppo
from ego_pose_ros.dynamics.reference import TakeReference
from ego_pose_ros.dynamics.rollout import imitation_env
from ego_pose_ros.dynamics.run_state import plain_values
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model


def train_policy(ref_paths: list[Path], out: str | Path, cfg: PPOConfig, resume: bool = False,
                 log=print, meta: dict | None = None,
                 init_from: str | Path | None = None, ray: str | None = None) -> dict:
    """Imitation training (stage 2) over the take references ``ref_paths``. The EgoPose
    baseline's action is centred on the mean true pose of these takes (its a_ref).
    ``init_from``: a checkpoint of the same variant and state whose networks and observation
    statistics a new run starts from (the kinematic run after an imitation run). ``ray``:
    see :func:`train_ppo`."""
    env_config = cfg.env
    if cfg.variant == "egopose":
        env_config = dataclasses.replace(env_config, action_ref=tuple(
            float(v) for v in mean_joint_angles(ref_paths)))
    make_env = functools.partial(imitation_env, [str(r) for r in ref_paths], cfg.variant,
                                 env_config.to_dict(), cfg.targets)
    start_from = None
    if init_from is not None:
        start_from = pol.load(init_from, JointLayout.from_model(load_model()).joint_names)
        if start_from["variant"] != cfg.variant:
            raise ValueError(f"{init_from}: a {start_from['variant']} checkpoint cannot start "
                             f"a {cfg.variant} run")
        meta = {**(meta or {}), "init_from": str(init_from)}
    return train_ppo(make_env, out, cfg, plain_values(env_config.to_dict()), resume, log, meta,
                     start_from, ray)


def mean_joint_angles(ref_paths: list[Path]) -> np.ndarray:
    """(J,) the mean true hinge angles over every frame of the takes."""
    layout = JointLayout.from_model(load_model())
    total, frames = np.zeros(layout.num_joints), 0
    for path in ref_paths:
        angles = layout.joint_angles(TakeReference.load(Path(path)).gt_qpos)
        total += angles.sum(axis=0)
        frames += len(angles)
    return total / max(frames, 1)
