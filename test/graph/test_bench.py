"""`ego_pose bench`: the physics, per-stage and training parts (the graph part is what
`ego_pose run`'s tests already run)."""

from __future__ import annotations

from ego_pose_ros.evaluation import bench as B


def test_physics_and_stages_report(tmp_path):
    physics = B.physics(steps=300)
    assert physics["sim_steps_per_s"] > 0 and physics["gym_humanoid_steps_per_s"] > 0
    assert physics["gym_humanoid_nv"] == 23 and physics["sim_nv"] >= 60
    assert physics["per_dof_ratio"] == round(physics["dof_steps_per_s"]
                                             / physics["gym_dof_steps_per_s"], 3)
    stages = B.stages()
    for key in ("optical_flow", "regressor_step", "object_detection", "policy_step",
                "message_conversion"):
        assert 0 < stages[key]["median_ms"] <= stages[key]["p95_ms"], key
    pd = B.pd_control_step(frames=20)
    assert set(pd) == {"450hz_python_pd", "450hz_servo", "150hz_python_pd", "150hz_servo"}
    assert all(v["median_ms"] > 0 for v in pd.values())
    report = {"machine": B.machine(), "date": "today", "physics": physics, "stages": stages,
              "pd_control_step": pd,
              "realtime_factor": None, "latency_p95_ms": None,
              "policy_step_ms": stages["policy_step"]["median_ms"], "ppo_samples_per_s": None}
    text = B.format_report(report)
    assert "per degree of freedom" in text and "policy_step_ms" in text and "NOT met" in text
    assert "150hz_servo" in text


def test_training_rates(tmp_path, sample_data, sample_refs):
    """The training part with the shipped PPO settings, both updates in every iteration (on
    the session's copy of the samples, its flow and references already cached)."""
    out = B.training(tmp_path, iterations=2, samples_per_iter=1024, data=sample_data)
    for workers in (1, 2):
        assert out[f"ppo_{workers}_worker_rollout_samples_per_s"] > \
            out[f"ppo_{workers}_worker_samples_per_s"] > 0
    assert out["ppo_samples_per_s"] == out["ppo_2_worker_samples_per_s"]
    assert out["kinematic_train_frames_per_s"] > 0
