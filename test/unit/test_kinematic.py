"""PoseReg: flow features, state conversions, the network, training, checkpoints, inference."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ego_pose_ros import checkpoint
from ego_pose_ros.dataset.reader import read_take
from ego_pose_ros.geometry import heading
from ego_pose_ros.kinematic import checkpoint as ckpt
from ego_pose_ros.kinematic.flow import FlowExtractor, flow_sequence
from ego_pose_ros.kinematic.infer import KinematicEstimator
from ego_pose_ros.kinematic.model import NetConfig, PoseRegNet
from ego_pose_ros.kinematic.state import StateLayout, integrate_state, qpos_to_state
from ego_pose_ros.kinematic.train import TrainConfig, train

from conftest import TINY_KINEMATIC as TINY


def test_flow_of_a_shifted_texture_is_the_shift():
    rng = np.random.default_rng(0)
    base = (rng.uniform(0, 255, (140, 200)) > 128).astype(np.uint8) * 255
    import cv2
    base = cv2.GaussianBlur(base, (0, 0), 2.0)
    frames = [np.repeat(base[10 + 0:130, 20 + 2 * k:180 + 2 * k, None], 3, axis=2)
              for k in range(3)]  # the view moves 2 px right per frame
    flow = flow_sequence(frames)
    assert flow.shape == (3, 2, 30, 40)
    assert np.all(flow[0] == 0)
    inner = flow[1:, :, 5:-5, 5:-5]
    assert np.median(inner[:, 0]) == pytest.approx(-2.0, abs=0.3)  # content moves left
    assert abs(np.median(inner[:, 1])) < 0.3


def test_flow_refuses_what_is_not_an_rgb_image():
    with pytest.raises(ValueError, match=r"expected an RGB image \(H, W, 3\) uint8, found float"):
        FlowExtractor().step(np.zeros((120, 160, 3)))


def test_state_round_trip_is_exact(retargeted, layout):
    qpos = retargeted["05_01"].motion.qpos
    z = qpos_to_state(layout, qpos, 30.0)
    assert z.shape == (len(qpos), StateLayout(layout.num_joints).dim)
    back = integrate_state(layout, z, 30.0, qpos[0, :2], float(heading(qpos[0, 3:7])))
    np.testing.assert_allclose(back[:, :3], qpos[:, :3], atol=1e-9)
    np.testing.assert_allclose(np.abs(np.sum(back[:, 3:7] * qpos[:, 3:7], axis=1)), 1.0,
                               atol=1e-9)
    np.testing.assert_allclose(back[:, 7:], qpos[:, 7:], atol=1e-12)


def test_streaming_and_batch_outputs_agree():
    torch.manual_seed(0)
    net = PoseRegNet(NetConfig()).eval()
    flow = torch.randn(1, 12, 2, 30, 40)
    with torch.no_grad():
        z_all, phi_all, _ = net(flow)
        state, zs = None, []
        for t in range(12):
            z, _, state = net(flow[:, t:t + 1], state)
            zs.append(z)
    torch.testing.assert_close(torch.cat(zs, dim=1), z_all, rtol=1e-5, atol=1e-6)


def test_a_tiny_training_run_lowers_the_loss(tiny_checkpoint):
    _, out, summary = tiny_checkpoint
    curves = ckpt.load(out)["curves"]
    # on whole takes (this data set is too small for test takes: the training takes)
    assert curves["test_step"][0] == 1 and curves["test_step"][-1] == TINY.max_steps
    assert curves["test_loss"][-1] < 0.8 * curves["test_loss"][0]
    assert summary["steps"] == TINY.max_steps
    assert out.with_suffix(".curves.png").stat().st_size > 5000


def test_resume_continues_from_the_checkpoint(tiny_checkpoint, tmp_path):
    data, out, _ = tiny_checkpoint
    import shutil
    copy = tmp_path / "resume.pt"
    shutil.copy(out, copy)
    more = TrainConfig(**{**TINY.__dict__, "max_steps": 160})
    summary = train(data, copy, more, resume=True, progress=False)
    assert summary["steps"] == 160
    assert ckpt.load(copy)["curves"]["train_step"] == list(range(1, 161))


def test_checkpoint_round_trips_and_streaming_equals_batch(tiny_checkpoint, layout):
    data, out, _ = tiny_checkpoint
    est = KinematicEstimator.from_checkpoint(out, layout)
    take = read_take(data / "take_0003", layout)
    flows = flow_sequence(take.images)
    qpos, states, phi = est.estimate_sequence(flows, take.qpos[0])
    est.reset(take.qpos[0])
    steps = [est.step(f) for f in flows]
    np.testing.assert_allclose(np.stack([s.qpos for s in steps]), qpos, atol=1e-4)
    np.testing.assert_allclose(np.stack([s.phi for s in steps]), phi, atol=1e-5)
    assert steps[0].qvel.shape == (layout.nv,) and phi.shape == (len(flows), 128)
    np.testing.assert_allclose(qpos[0, :2], take.qpos[0, :2])  # starts where told


def test_wrong_checkpoints_fail_clearly(tiny_checkpoint, tmp_path, layout):
    _, out, _ = tiny_checkpoint
    payload = ckpt.load(out)
    payload["joint_names"] = payload["joint_names"][:-3]
    checkpoint.save(tmp_path / "layout.pt", payload)
    with pytest.raises(checkpoint.CheckpointError, match="wrong joint layout"):
        KinematicEstimator.from_checkpoint(tmp_path / "layout.pt", layout)
    torch.save({"format": "something else"}, tmp_path / "other.pt")
    with pytest.raises(checkpoint.CheckpointError, match="expected a ego_pose_ros/kinematic"):
        ckpt.load(tmp_path / "other.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(checkpoint.CheckpointError, match="junk.pt: not a readable"):
        ckpt.load(tmp_path / "junk.pt")


def test_malformed_flow_input_is_refused(tiny_checkpoint, layout):
    _, out, _ = tiny_checkpoint
    est = KinematicEstimator.from_checkpoint(out, layout)
    est.reset_root([0.0, 0.0], 0.0)
    with pytest.raises(ValueError,
                       match=r"expected flow of shape \(2, 30, 40\), found \(30, 40\)"):
        est.step(np.zeros((30, 40)))
    bad = np.zeros((2, 30, 40))
    bad[0, 3, 3] = np.nan
    with pytest.raises(ValueError, match="NaN or inf"):
        est.step(bad)


def test_the_cross_subject_split_trains_without_the_held_out_subject(tiny_checkpoint, tmp_path,
                                                                    layout):
    """A run on cross_subject_split trains on the takes of the subjects it does not hold out
    and tests on the others, and cannot resume a run of the other split."""
    from ego_pose_ros.dataset.generate import CROSS_SUBJECT_TEST
    from ego_pose_ros.dataset.reader import load_manifest
    from ego_pose_ros.kinematic.train import load_split

    data, out, _ = tiny_checkpoint
    takes = load_manifest(data)["takes"]
    held = sorted(t["id"] for t in takes if t["subject"] in CROSS_SUBJECT_TEST)
    assert held and len(held) < len(takes)  # the small data set has both kinds
    test = load_split(data, layout, "test", split_key="cross_subject_split")
    train_ = load_split(data, layout, "train", split_key="cross_subject_split")
    assert test.ids == held and sorted(train_.ids + test.ids) == sorted(t["id"] for t in takes)
    cross = TrainConfig(**{**TINY.__dict__, "max_steps": 2, "split_key": "cross_subject_split"})
    train(data, tmp_path / "cross.pt", cross, progress=False)
    meta = ckpt.load(tmp_path / "cross.pt")["data"]
    assert (meta["split_key"], meta["train_takes"], meta["test_takes"]) == (
        "cross_subject_split", len(takes) - len(held), len(held))
    import shutil
    shutil.copy(out, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="trained on the 'split' split; cannot resume"):
        train(data, tmp_path / "other.pt", cross, resume=True, progress=False)
    with pytest.raises(ValueError, match="split_key must be one of"):
        TrainConfig(split_key="subject")
    # evaluate-kinematic scores the held-out subjects' takes, and only them
    from ego_pose_ros.evaluation.evaluate_kinematic import evaluate_kinematic
    result = evaluate_kinematic(data, tmp_path / "cross.pt", "test",
                                split_key="cross_subject_split")
    assert sorted(t["id"] for t in result["takes"]) == held
    assert result["split_key"] == "cross_subject_split"
    # the held-out subjects' states against the training normalisation, per subject
    subjects = {t["subject"] for t in takes if t["subject"] in CROSS_SUBJECT_TEST}
    assert set(result["state_shift"]) == subjects
    for row in result["state_shift"].values():
        assert row["frames"] > 0 and np.isfinite(row["tilt_msz"]) and row["angles_msz"] > 0
        assert len(row["largest_offsets"]) == 4
