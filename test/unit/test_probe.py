"""`ego_pose probe-policy`: fixed start states, the policy's mean, every term per step."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ego_pose_ros.dynamics.policy import CHECKPOINT_DIR
from ego_pose_ros.dynamics.reference import TakeReference
from ego_pose_ros.evaluation.probe import format_probe, probe_policy, start_states

EGOPOSE = CHECKPOINT_DIR / "policy_egopose.pt"


def test_the_start_states_are_the_seeds_and_leave_a_whole_window(sample_refs):
    refs = [TakeReference.load(p) for p in sample_refs]
    a = start_states(refs, 40, 15, seed=3, kinematic_fraction=0.5)
    assert a == start_states(refs, 40, 15, seed=3, kinematic_fraction=0.5)
    assert a != start_states(refs, 40, 15, seed=4, kinematic_fraction=0.5)
    assert all(0 <= f < refs[i].num_frames - 16 for i, f, _ in a)
    assert {init for *_, init in a} == {"kinematic", "ground_truth"}
    assert {init for *_, init in start_states(refs, 10, 15, 3, 0.0)} == {"ground_truth"}
    with pytest.raises(ValueError, match="no take has more than 1001 frames"):
        start_states(refs, 1, 1000, 3, 0.5)


def test_egopose_with_a_zero_action_is_its_untrained_policy(sample_data, sample_refs, tmp_path):
    """The untrained EgoPose policy (its last layer at zero) holds a_ref: the zero action."""
    payload = torch.load(EGOPOSE, map_location="cpu", weights_only=False)
    last = max(k for k in payload["policy"] if k.endswith(".weight"))
    payload["policy"][last].zero_()
    payload["policy"][last.replace("weight", "bias")].zero_()
    untrained = tmp_path / "untrained.pt"
    torch.save(payload, untrained)

    kw = dict(split="train", starts=6, steps=4, seed=1)
    zero = probe_policy(sample_data, EGOPOSE, zero_action=True, **kw)
    held = probe_policy(sample_data, untrained, **kw)
    trained = probe_policy(sample_data, EGOPOSE, **kw)
    assert zero["variant"] == "egopose" and zero["falls"] == 0
    assert list(zero["by_step"]) == ["reward", "r_p", "r_e", "r_rv", "r_rq", "r_rp"]
    for name, values in zero["by_step"].items():
        assert len(values) == 4
        np.testing.assert_allclose(held["by_step"][name], values, atol=1e-9)
    assert trained["by_step"]["r_p"] != zero["by_step"]["r_p"]
    # the weighted terms make the reward, step by step
    w = {"r_p": 0.3, "r_e": 0.2, "r_rv": 0.1, "r_rq": 0.2, "r_rp": 0.2}
    total = sum(w[k] * np.array(zero["by_step"][k]) for k in w)
    np.testing.assert_allclose(zero["by_step"]["reward"], total, atol=1e-9)
    assert zero["late"]["r_p"] == pytest.approx(np.mean(zero["by_step"]["r_p"][2:]))
    text = format_probe(zero)
    assert "zero action" in text and "| r_p |" in text and "6 starts of 4 steps" in text


def test_a_probe_needs_two_steps(sample_data):
    with pytest.raises(ValueError, match="expected starts >= 1 and steps >= 2, found 5 and 1"):
        probe_policy(sample_data, EGOPOSE, steps=1, starts=5)
