"""The command line's verbs as a user runs them: separate processes, their JSON output, and
their exit codes on bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ego_pose_ros.dynamics import policy as pol

EGO_POSE = Path(sys.executable).parent / "ego_pose"
SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "samples" / "take_0001"


def test_cli_exit_code_2_on_bad_input(tmp_path):
    out = subprocess.run([str(EGO_POSE), "generate", "--bvh-dir", str(tmp_path / "none"),
                          "--out", str(tmp_path / "o"), "--takes", "1", "--seed", "0"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert "expected a folder of BVH files" in out.stderr and "Traceback" not in out.stderr


def test_finetune_cli_writes_a_policy_the_runner_takes(pretrained, tmp_path, layout):
    exe = Path(sys.executable).parent / "ego_pose"
    out = tmp_path / "ft.pt"
    cfg = tmp_path / "ft.yaml"
    cfg.write_text("ppo:\n  samples_per_iter: 512\n  iterations: 2\n  workers: 1\n"
                   "  value_warmup_iters: 1\n")
    run = subprocess.run([str(exe), "finetune", "--bag", str(SAMPLE), "--policy",
                          str(pretrained), "--out", str(out), "--config", str(cfg), "--quiet"],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout)
    assert summary["iterations"] == 2 and summary["take"] == "take_0001"
    payload = pol.load(out, layout.joint_names)
    assert payload["finetuned_on"] == str(SAMPLE)
    assert payload["env_config"] == pol.load(pretrained)["env_config"]
    runner = pol.PolicyRunner.from_checkpoint(out, layout)
    assert runner.variant == "ours"
    bad = subprocess.run([str(exe), "finetune", "--bag", str(tmp_path / "none"), "--policy",
                          str(pretrained), "--out", str(out)], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and "error:" in bad.stderr


def test_evaluate_policy_cli_json(sample_data, tiny_policy):
    exe = Path(sys.executable).parent / "ego_pose"
    run = subprocess.run([str(exe), "evaluate-policy", "--data", str(sample_data), "--policy",
                          str(tiny_policy), "--split", "all", "--json"],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    assert set(out) == {"policy", "zero_residual"}
    for method in out.values():
        assert set(method) == {"sit", "push", "avoid", "overall"}
        for row in method.values():
            assert set(row) == {"E_root", "E_joint", "E_vel", "A_accel", "E_mpjpe", "success",
                                "foot_skate_mm", "penetration_mm", "float_mm", "fall_resets",
                                "failsafe_resets", "force_N", "torque_Nm", "root_cm",
                                "tilt_deg", "yaw_deg"}
            assert all(np.isfinite(v) for v in row.values())  # sit, push, avoid: a success
            assert 0.0 <= row["success"] <= 1.0
    bad = subprocess.run([str(exe), "evaluate-policy", "--data", str(sample_data), "--policy",
                          str(sample_data / "manifest.json")], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and "not a readable torch checkpoint" in bad.stderr


def test_evaluate_kinematic_json_shape(tiny_checkpoint):
    import json
    import subprocess
    import sys
    from pathlib import Path

    from ego_pose_ros.dataset.reader import load_manifest

    data, out, _ = tiny_checkpoint
    exe = Path(sys.executable).parent / "ego_pose"
    run = subprocess.run([str(exe), "evaluate-kinematic", "--data", str(data), "--ckpt", str(out),
                          "--split", "all", "--json"], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout)
    keys = {"E_root", "E_joint", "E_vel", "A_accel", "E_mpjpe"}
    assert set(result["state_shift"]) == {t["subject"] for t in
                                          load_manifest(data)["takes"]}
    for name in ("model", "model_vio", "reference"):
        assert set(result[name]) == {"overall", "sit", "push", "avoid", "walk"}
        for row in result[name].values():
            assert set(row) == keys and all(np.isfinite(v) for v in row.values())
    # the reference follows VIO: its root error stays small; the untrained model drifts
    assert result["reference"]["overall"]["E_root"] < 1.0
    # placed on VIO, the same poses lose the drift: the same joints, a root that follows
    for action, row in result["model_vio"].items():
        assert row["E_joint"] == pytest.approx(result["model"][action]["E_joint"])
        assert row["E_root"] < result["model"][action]["E_root"]


def test_the_cli_names_a_bad_data_folder(tmp_path):
    exe = Path(sys.executable).parent / "ego_pose"
    run = subprocess.run([str(exe), "evaluate", "--data", str(tmp_path / "none"), "--out",
                          str(tmp_path / "o"), "--no-finetune"], capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 2 and "no manifest" in run.stderr
