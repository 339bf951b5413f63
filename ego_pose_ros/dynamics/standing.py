"""Can the body stand and walk under plain PD? Two measurements of the humanoid and its gains.

- :func:`stand_seconds`: a neutral pose (straight legs, the soles on the floor) tracked by PD at
  its own pose, from rest, until it falls or tilts past ``FALL_TILT_DEG``; capped.
- :func:`walk_falls`: PD tracking of motions' own true poses (with their joint velocities as
  feed-forward), reset to the truth after each fall: what a controller with no balance of its
  own does with ground truth. No residual, no external force. With ``balance``, the same PD
  tracking plus the balance feedback of dynamics/balance.py (still the body's own joint
  torques only).

Both run the policy's simulation (:class:`SceneSim` at the environment's rate, an empty scene),
so they measure the physics that training and inference use. ``ego_pose build-humanoid --check
--json`` prints them as ``stands_s``, ``gt_walk_falls`` and ``gt_walk_falls_balanced``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ego_pose_ros.dataset.poses import stand_pose
from ego_pose_ros.dynamics.balance import BalanceGains
from ego_pose_ros.dynamics.sim import SceneSim
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import cmu_dir
from ego_pose_ros.motion.retarget import load_motion

FALL_TILT_DEG = 30.0  # a stance this far from upright counts as fallen
FPS = 30.0


def pelvis_tilt_deg(data: mujoco.MjData, pelvis: int) -> float:
    """Angle (deg) between the pelvis's up axis and the world's."""
    return float(np.degrees(np.arccos(np.clip(data.xmat[pelvis, 8], -1.0, 1.0))))


def on_floor(model: mujoco.MjModel, layout: JointLayout, qpos: np.ndarray) -> np.ndarray:
    """The pose moved up or down so that its lowest sole point touches the floor."""
    q = np.array(qpos, float)
    data = mujoco.MjData(model)
    data.qpos[:layout.nq] = q
    mujoco.mj_kinematics(model, data)
    q[layout.root_qpos + 2] -= float(data.site_xpos[layout.foot_site_ids, 2].min())
    return q


def standing_sim(layout: JointLayout, joint_angles: np.ndarray, physics_hz: float = 150.0,
                 substeps: int = 5, **contacts) -> SceneSim:
    """An empty scene with the pose of these hinge angles upright at the origin, its lowest
    sole point on the floor, at rest (``contacts``: SceneSim's ``contact_timeconst``,
    ``floor_margin``)."""
    sim = SceneSim([], layout, physics_hz, substeps, **contacts)
    q = layout.compose_qpos(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0, 0.0]),
                            np.asarray(joint_angles, float))
    sim.reset(on_floor(sim.model, layout, q))
    return sim


def stand_seconds(layout: JointLayout, joint_angles: np.ndarray, cap_s: float = 10.0,
                  physics_hz: float = 150.0, substeps: int = 5) -> float:
    """How long (s, at most ``cap_s``) the pose with these hinge angles, upright at the
    origin, stands under PD tracking of itself."""
    sim = standing_sim(layout, joint_angles, physics_hz, substeps)
    pelvis = sim.model.body("pelvis").id
    steps = int(round(cap_s * FPS))
    for t in range(steps):
        if sim.step(joint_angles) or pelvis_tilt_deg(sim.data, pelvis) > FALL_TILT_DEG:
            return t / FPS
    return cap_s


@dataclass
class WalkFalls:
    falls: int  # over all motions
    seconds: float  # of motion tracked
    per_motion: dict[str, int]

    @property
    def per_6s(self) -> float:
        """Falls per 6 s (a take's length)."""
        return 6.0 * self.falls / self.seconds if self.seconds else 0.0


def walk_falls(layout: JointLayout, motions: list[tuple[str, np.ndarray, np.ndarray]],
               physics_hz: float = 150.0, substeps: int = 5,
               feedforward: bool = True, balance: BalanceGains | None = None) -> WalkFalls:
    """PD tracking of each (name, qpos (T, nq), qvel (T, nv)) at 30 fps from its first true
    state; after a fall the humanoid is put back on the truth of that frame. ``balance``:
    with :mod:`~ego_pose_ros.dynamics.balance`'s feedback toward the true state."""
    sim = SceneSim([], layout, physics_hz, substeps)
    per, frames = {}, 0
    for name, qpos, qvel in motions:
        sim.reset(qpos[0], qvel[0])
        falls = 0
        for t in range(1, len(qpos)):
            vel = layout.joint_velocities(qvel[t]) if feedforward else None
            ref = None if balance is None else (balance, qpos[t], qvel[t])
            if sim.step(layout.joint_angles(qpos[t]), vel, None, ref):
                falls += 1
                sim.reset(qpos[t], qvel[t])
        per[name] = falls
        frames += len(qpos)
    return WalkFalls(sum(per.values()), frames / FPS, per)


def physics_check(model: mujoco.MjModel) -> dict:
    """Whether the body stands and walks under plain PD (`ego_pose build-humanoid --check
    --json`): ``stands_s``
    for two neutral poses, the T-pose and the shipped walks' mean posture (straight legs),
    ``gt_walk_falls``, falls of PD tracking of every shipped walk's own poses, and
    ``gt_walk_falls_balanced``, the same with the balance feedback (dynamics/balance.py)."""
    layout = JointLayout.from_model(model)
    motions = []
    for path in sorted(cmu_dir().glob("*.bvh")):
        m = load_motion(path, model).motion
        motions.append((path.stem, m.qpos, m.qvel))
    walk_mean = np.concatenate([layout.joint_angles(q) for _, q, _ in motions])
    poses = {"t_pose": stand_pose(layout, np.zeros((1, layout.num_joints))),
             "walk_mean": stand_pose(layout, walk_mean)}
    stands = {k: stand_seconds(layout, a) for k, a in poses.items()}
    falls = walk_falls(layout, motions)
    balanced = walk_falls(layout, motions, balance=BalanceGains())
    return {"stands_s": min(stands.values()), "stands_s_per_pose": stands,
            "gt_walk_falls": falls.falls, "gt_walk_seconds": round(falls.seconds, 2),
            "gt_walk_falls_per_6s": round(falls.per_6s, 3),
            "gt_walk_falls_per_clip": falls.per_motion,
            "gt_walk_falls_balanced": balanced.falls,
            "gt_walk_falls_balanced_per_6s": round(balanced.per_6s, 3)}
