"""Forward kinematics of qpos sequences with MuJoCo (mj_kinematics, no dynamics)."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass
class Poses:
    """World poses of every body and site of a model over T frames."""

    body_pos: np.ndarray  # (T, nbody, 3)
    body_quat: np.ndarray  # (T, nbody, 4) w x y z
    site_pos: np.ndarray  # (T, nsite, 3)
    site_mat: np.ndarray  # (T, nsite, 3, 3)


def forward_kinematics(model: mujoco.MjModel, qpos: np.ndarray,
                       data: mujoco.MjData | None = None) -> Poses:
    """Body and site poses for each row of ``qpos`` (T, nq)."""
    qpos = np.atleast_2d(np.asarray(qpos, float))
    if qpos.shape[1] != model.nq:
        raise ValueError(f"expected qpos rows of length nq={model.nq}, found shape {qpos.shape}")
    data = mujoco.MjData(model) if data is None else data
    T = qpos.shape[0]
    out = Poses(np.empty((T, model.nbody, 3)), np.empty((T, model.nbody, 4)),
                np.empty((T, model.nsite, 3)), np.empty((T, model.nsite, 3, 3)))
    for t in range(T):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        out.body_pos[t] = data.xpos
        out.body_quat[t] = data.xquat
        out.site_pos[t] = data.site_xpos
        out.site_mat[t] = data.site_xmat.reshape(-1, 3, 3)
    return out


def finite_difference_qvel(model: mujoco.MjModel, qpos: np.ndarray, dt: float) -> np.ndarray:
    """qvel (T, nv) from a qpos sequence by central differences (one-sided at the ends),
    with mj_differentiatePos so that the free joint's quaternion is handled on the manifold."""
    qpos = np.atleast_2d(np.asarray(qpos, float))
    T = qpos.shape[0]
    qvel = np.zeros((T, model.nv))
    if T < 2:
        return qvel
    for t in range(T):
        a, b = max(t - 1, 0), min(t + 1, T - 1)
        mujoco.mj_differentiatePos(model, qvel[t], (b - a) * dt, qpos[a], qpos[b])
    return qvel
