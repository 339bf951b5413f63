"""The balance feedback of PD tracking: additive to PD, made of the legs' own torques within
their limits, and it keeps a body on the shipped walks up far more often than plain PD."""

from __future__ import annotations

import numpy as np
import pytest

from ego_pose_ros.dataset.poses import stand_pose
from ego_pose_ros.dynamics.balance import BalanceFeedback, BalanceGains
from ego_pose_ros.dynamics.sim import SceneSim
from ego_pose_ros.dynamics.standing import standing_sim, walk_falls
from ego_pose_ros.humanoid.model import cmu_dir
from ego_pose_ros.motion.retarget import load_motion

ZERO = BalanceGains(**{k: 0.0 for k in BalanceGains().to_dict() if k != "single_support"})


def _walk(model, name="07_01"):
    m = load_motion(cmu_dir() / f"{name}.bvh", model).motion
    return m.qpos, m.qvel


def test_with_zero_gains_it_is_plain_pd_tracking(model, layout):
    qpos, qvel = _walk(model)
    plain, fed = SceneSim([], layout), SceneSim([], layout)
    for sim in (plain, fed):
        sim.reset(qpos[0], qvel[0])
    for t in range(1, 40):
        angles, vel = layout.joint_angles(qpos[t]), layout.joint_velocities(qvel[t])
        plain.step(angles, vel)
        fed.step(angles, vel, None, (ZERO, qpos[t], qvel[t]))
    np.testing.assert_allclose(fed.qpos(), plain.qpos(), atol=1e-9)


def test_it_acts_through_the_legs_within_their_limits(model, layout):
    qpos, qvel = _walk(model)
    sim = SceneSim([], layout)
    sim.reset(qpos[0], qvel[0])
    tilted = qpos.copy()  # a target root tilted 10 deg about x: the feedback must work hard
    half = np.radians(10.0) / 2
    tilted[:, 3:7] = np.array([np.cos(half), np.sin(half), 0.0, 0.0])
    feedback = BalanceFeedback(sim.model, layout, BalanceGains())
    shares = feedback.stance_shares(sim.data)
    assert shares.sum() == pytest.approx(1.0) and shares.min() >= 0.0
    tau = feedback.leg_torques(sim.data, tilted[1], qvel[1], shares)
    legs = np.concatenate(feedback.hinges)
    assert np.abs(tau[legs]).max() > 10.0
    assert np.all(np.delete(tau, legs) == 0.0)  # no torque outside the legs
    act = layout.actuator_of_joint
    for t in range(1, 20):
        sim.step(layout.joint_angles(qpos[t]), None, None, (BalanceGains(), tilted[t], qvel[t]))
        assert np.all(np.abs(sim.data.actuator_force[act]) <= layout.torque_limit + 1e-9)
        assert not sim.data.xfrc_applied.any() and not sim.data.qfrc_applied.any()


def test_a_body_in_the_air_gets_no_stance_torque(layout):
    angles = stand_pose(layout, np.zeros((1, layout.num_joints)))
    sim = standing_sim(layout, angles)
    q = sim.qpos()
    q[layout.root_qpos + 2] += 0.5  # half a metre above the floor
    sim.reset(q)
    feedback = BalanceFeedback(sim.model, layout, BalanceGains())
    shares = feedback.stance_shares(sim.data)
    assert not shares.any()
    assert not feedback.leg_torques(sim.data, q, np.zeros(layout.nv), shares).any()


def test_it_cuts_the_falls_of_pd_tracking_of_the_shipped_walks(model, layout):
    walks = [(p.stem, *_walk(model, p.stem)) for p in sorted(cmu_dir().glob("*.bvh"))[:10]]
    plain = walk_falls(layout, walks)
    balanced = walk_falls(layout, walks, balance=BalanceGains())
    assert plain.falls >= 10 and balanced.falls <= plain.falls / 2


def test_a_policy_does_not_take_the_feedback(layout):
    from ego_pose_ros.dynamics.policy import DEFAULT_CHECKPOINT, PolicyRunner, load

    payload = load(DEFAULT_CHECKPOINT, layout.joint_names)
    with pytest.raises(ValueError, match="plain PD tracking it was trained on"):
        PolicyRunner(payload, layout, balance=BalanceGains())


def test_sweep_balance_measures_each_setting_on_the_truth(sample_data):
    from ego_pose_ros.evaluation.balance_sweep import format_sweep, settings, sweep_balance

    names = [n for n, _ in settings()]
    assert names[:2] == ["plain PD", "shipped"] and len(names) == len(set(names))
    result = sweep_balance(sample_data, "all", 1, variations={"step_cv": (0.0,)})
    assert result["takes"] == 3
    assert [r["setting"] for r in result["rows"]] == ["plain PD", "shipped", "step_cv=0"]
    plain, shipped = result["rows"][0], result["rows"][1]
    assert plain["gains"] is None and shipped["gains"] == BalanceGains().to_dict()
    assert shipped["overall"] < plain["overall"]
    assert result["best"] in ("shipped", "step_cv=0")
    assert "| plain PD |" in format_sweep(result)
    with pytest.raises(ValueError, match="every must be at least 1, found 0"):
        sweep_balance(sample_data, "all", 0)
