"""`ego_pose evaluate`: every method on the sample takes, results.json, RESULTS.md, resume."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from ego_pose_ros.dynamics.config import EnvConfig
from ego_pose_ros.dynamics.finetune import FINETUNE_PPO, FinetuneConfig
from ego_pose_ros.evaluation import benchmark as B
from ego_pose_ros.evaluation import provenance, rows, tables

TINY = FinetuneConfig(ppo=dataclasses.replace(FINETUNE_PPO, workers=0, samples_per_iter=256,
                                              iterations=1, epochs=1, minibatch=128,
                                              value_warmup_iters=0))


@pytest.fixture(scope="module")
def evaluated(sample_data, sample_refs, tmp_path_factory):
    from ego_pose_ros.dynamics.ppo import PPOConfig
    from ego_pose_ros.dynamics.train import train_policy

    rfc = tmp_path_factory.mktemp("rfc") / "rfc.pt"  # one more method: residual root forces
    train_policy(sample_refs, rfc, PPOConfig(variant="ours_rfc", workers=0, samples_per_iter=256,
                                             iterations=1, epochs=1, minibatch=128,
                                             value_warmup_iters=0, env=EnvConfig(horizon=10),
                                             hidden=(32, 32)), log=lambda *_: None)
    out = tmp_path_factory.mktemp("bench") / "out"
    config = B.BenchmarkConfig(split="all", actions=("sit", "push"), ablation_takes=1,
                               finetune=TINY, media_stride=6)
    # the same checkpoint stands in for an imitation policy: the row's plumbing
    return out, B.evaluate_benchmark(sample_data, out, config, command="test",
                                     log=lambda *_: None, rfc=rfc, imitation=rfc)


def test_every_method_and_table_has_its_numbers(evaluated):
    out, result = evaluated
    on_disk = json.loads((out / "results.json").read_text())
    assert set(rows.METHODS) | {"ablation", "cross_subject", "meta"} <= set(on_disk)
    for method in rows.METHODS:
        per_action = on_disk[method]
        assert set(per_action) == {"sit", "push", "overall"}  # the first two sample takes
        for row in per_action.values():
            assert set(rows.ROW_KEYS) <= set(row)
            assert all(row[k] is not None and row[k] >= 0 for k in rows.MAIN_KEYS)
            assert row["success"] in (0.0, 0.5, 1.0)
    assert on_disk["poseReg"]["overall"]["fall_resets"] == 0.0
    assert on_disk["poseReg_vio"]["overall"]["failsafe_resets"] == 0.0
    # placed on VIO: the regressor's joints, a root that no longer drifts
    for action in ("sit", "push"):
        vio, seed = on_disk["poseReg_vio"][action], on_disk["poseReg"][action]
        assert vio["E_joint"] == pytest.approx(seed["E_joint"])
        assert vio["E_root"] < seed["E_root"]
    # PD tracking of the truth itself, plain and with the balance feedback: their falls are
    # what every other row reads against
    for row in ("ground_truth_pd", "ground_truth"):
        assert on_disk[row]["overall"]["E_root"] >= 0.0
        assert on_disk[row]["overall"]["failsafe_resets"] == 0.0  # no fail-safe there
        assert on_disk[row]["overall"]["force_N"] == 0.0  # and no external help
    assert on_disk["ground_truth"]["overall"]["E_mpjpe"] != \
        on_disk["ground_truth_pd"]["overall"]["E_mpjpe"]
    # a controller with balance on the same truth, under its own fail-safe
    assert on_disk["ground_truth_policy"]["overall"]["E_joint"] >= 0.0
    assert on_disk["ground_truth_policy"]["overall"]["force_N"] >= 0.0
    # only the residual-force method gets help, and the tables say how much
    assert on_disk["ours_rfc"]["overall"]["force_N"] >= 0.0
    assert on_disk["ours"]["overall"]["force_N"] == 0.0
    assert "ours_rfc below PoseReg and EgoPose on E_root" in "\n".join(tables.checks(result))
    assert set(on_disk["ablation"]) == {name for name, _ in rows.ABLATION_ROWS}
    # the ablation's own rows are the methods' rows on the same takes
    assert on_disk["ablation"]["residual"]["sit"] == on_disk["ours"]["sit"]
    assert on_disk["ablation"]["full_lambda"]["push"] == on_disk["ours_finetuned"]["push"]
    text = (out / "RESULTS.md").read_text()
    assert text.startswith("# Benchmark results") and "`test`" in text
    for heading in ("## Single-subject", "## Where the root error lies", "## Cross-subject",
                    "## Ablation", "## What the tables show"):
        assert heading in text
    assert f"{result['ours']['sit']['E_root']:.3f}" in text
    # E_root's parts: placed on VIO, the regressor's root is nearer the truth's
    vio, seed = on_disk["poseReg_vio"]["overall"], on_disk["poseReg"]["overall"]
    assert 0.0 <= vio["root_cm"] < seed["root_cm"] and 0.0 <= vio["tilt_deg"] < 90.0
    assert f"{seed['root_cm']:.3f}" in text.split("## Where the root error lies")[1]
    # a video and a strip of each ablation take, linked from RESULTS.md
    media = on_disk["meta"]["media"]
    assert sorted(media) == ["media/take_0000_sit.jpg", "media/take_0000_sit.mp4",
                             "media/take_0001_push.jpg", "media/take_0001_push.mp4"]
    assert all((out / m).stat().st_size > 1000 for m in media)
    assert "(media/take_0000_sit.jpg)" in text
    # what each fine-tuning cost, from its log, and a curve per ablation take
    cost = on_disk["finetune_cost"]
    assert set(cost) == set(B.FINETUNE_VARIANTS) and cost["full_lambda"]["takes"] == 2
    log = json.loads((out / "finetuned" / "take_0000" / "head_only.train.json").read_text())
    assert cost["head_only"]["takes"] == 2 and cost["head_only"]["iterations"] >= 1
    assert cost["head_only"]["samples"] >= sum(h["samples"] for h in log["history"]) / 2
    assert 0.0 < cost["head_only"]["minutes"] < 10.0
    assert 0.0 <= cost["full_lambda"]["head_error_m_last"] < 1.0
    # every run was checked against VIO, and the log says what the check found
    assert cost["head_only"]["checked"] == 2 and 0 <= cost["head_only"]["accepted"] <= 2
    assert log["vio_check"]["accepted"] in (True, False)
    assert f"| {cost['head_only']['accepted']} of 2 |" in text
    curves = on_disk["meta"]["finetune_curves"]
    assert curves == ["media/take_0000_finetune.png", "media/take_0001_finetune.png"]
    assert all((out / c).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for c in curves)
    assert "| head_only | 2 |" in text and "(media/take_0001_finetune.png)" in text


def test_a_rerun_reuses_the_fine_tuned_checkpoints(evaluated, sample_data):
    out, result = evaluated
    ckpts = sorted((out / "finetuned").rglob("*.pt"))
    assert len(ckpts) == 2 * len(B.FINETUNE_VARIANTS)
    stamps = [p.stat().st_mtime_ns for p in ckpts]
    media = sorted(p for p in (out / "media").iterdir() if p.suffix in (".mp4", ".jpg"))
    media_stamps = [p.stat().st_mtime_ns for p in media]
    again = B.evaluate_benchmark(sample_data, out, B.BenchmarkConfig(
        split="all", takes=2, finetune=TINY), log=lambda *_: None)  # the same two takes
    assert [p.stat().st_mtime_ns for p in ckpts] == stamps
    # the videos and strips of unchanged trajectories are not rendered again
    assert len(media) == 4 and [p.stat().st_mtime_ns for p in media] == media_stamps
    assert sorted(again["meta"]["media"]) == sorted(f"media/{p.name}" for p in media)
    assert again["ours_finetuned"] == result["ours_finetuned"]


def test_a_rerun_with_another_checkpoint_recomputes_its_rows(evaluated, sample_data, tmp_path):
    import shutil

    from ego_pose_ros.dynamics.ppo import PPOConfig
    from ego_pose_ros.dynamics.reference import checkpoint_digest, reference_paths
    from ego_pose_ros.dynamics.train import train_policy

    first, result = evaluated
    out = tmp_path / "out"
    shutil.copytree(first, out)
    other = tmp_path / "rfc_seed1.pt"
    train_policy(reference_paths(sample_data, None), other, PPOConfig(
        variant="ours_rfc", seed=1, workers=0, samples_per_iter=256, iterations=1, epochs=1,
        minibatch=128, value_warmup_iters=0, env=EnvConfig(horizon=10), hidden=(32, 32)),
        log=lambda *_: None)
    tuned = {p: p.stat().st_mtime_ns for p in (out / "finetuned").rglob("*.pt")}
    again = B.evaluate_benchmark(sample_data, out, B.BenchmarkConfig(
        split="all", actions=("sit", "push"), finetune_enabled=False, media=False),
        log=lambda *_: None, rfc=other)
    for entry in again["per_take"]:
        assert entry["checkpoints"]["ours_rfc"] == checkpoint_digest(other)
        assert entry["checkpoints"]["ours"] == checkpoint_digest(result["meta"]["policy"])
    assert again["ours_rfc"]["overall"] != result["ours_rfc"]["overall"]
    assert again["ours"]["overall"] == result["ours"]["overall"]  # the same model's numbers
    # ours did not change, so its fine-tunings stay
    assert {p: p.stat().st_mtime_ns for p in tuned} == tuned


def test_an_unknown_action_is_named(sample_data, tmp_path):
    with pytest.raises(ValueError, match="actions must be among"):
        B.evaluate_benchmark(sample_data, tmp_path, B.BenchmarkConfig(actions=("dance",)))


def test_a_cross_subject_run_fills_the_cross_subject_table(evaluated, sample_data, sample_refs,
                                                            tmp_path):
    """take_0002's subject is held out by the samples' cross_subject_split: a cross-subject
    run evaluates it alone, and a single-subject run shows that run's numbers as its
    cross-subject table, saying which models they come from."""
    out, _ = evaluated
    quick = dict(finetune_enabled=False, media=False)
    cross = B.evaluate_benchmark(sample_data, tmp_path / "cross", B.BenchmarkConfig(
        split="test", split_key="cross_subject_split", **quick), command="cross run",
        log=lambda *_: None)
    assert [e["id"] for e in cross["per_take"]] == ["take_0002"]
    cross_text = (tmp_path / "cross" / "RESULTS.md").read_text()
    assert "## Held-out subjects (cross_subject_split)" in cross_text
    assert "## Single-subject" not in cross_text
    assert set(cross["ours"]) == {"avoid", "overall"}
    single = B.evaluate_benchmark(sample_data, tmp_path / "single", B.BenchmarkConfig(
        split="all", actions=("sit",), **quick), command="single run", log=lambda *_: None,
        cross_subject=tmp_path / "cross" / "results.json")
    assert single["cross_subject"]["ours"] == cross["ours"]
    assert single["meta"]["cross_subject_run"]["command"] == "cross run"
    text = (tmp_path / "single" / "RESULTS.md").read_text()
    # the shipped models were trained on `split`, whose train set holds subject 02's takes
    assert "`cross run`" in text and "NOT a cross-subject result" in text
    assert f"{cross['egopose']['avoid']['E_root']:.3f}" in text
    # a single-subject run's results are not a cross-subject table
    with pytest.raises(ValueError, match="expected the results.json of an `ego_pose evaluate "
                                         "--split-key cross_subject_split` run"):
        B.evaluate_benchmark(sample_data, tmp_path / "x", B.BenchmarkConfig(**quick),
                             cross_subject=out / "results.json")


def test_a_cross_subject_table_from_models_that_saw_the_subjects_says_so(evaluated):
    out, result = evaluated
    assert result["meta"]["models_trained_on"] == dict.fromkeys(
        ("ours", "egopose", "kinematic", "ours_rfc", "ground_truth_policy"), "split")
    run = {**result, "meta": {**result["meta"], "split_key": "cross_subject_split",
                              "results": "x/results.json"}}
    single = {**result, "meta": {**result["meta"], "cross_subject_run": run["meta"]},
              "cross_subject": {m: result[m] for m in rows.METHODS}}
    text = tables.format_results(single)
    assert "NOT a cross-subject result" in text and "ours on `split`" in text
    held_out = dict.fromkeys(("ours", "egopose", "kinematic"), "cross_subject_split")
    run["meta"]["models_trained_on"] = held_out
    text = tables.format_results(single)
    assert "never saw these subjects" in text and "NOT a cross-subject" not in text
    # the ours_rfc and imitation policies are named and checked too, where a run has them
    ckpts = Path(B.__file__).resolve().parents[1] / "checkpoints"
    xs_rfc = ckpts / "policy_ours_rfc_vio_cross_subject.pt"
    trained = provenance.trained_on(ckpts / "policy_ours_cross_subject.pt",
                                    ckpts / "policy_egopose_cross_subject.pt",
                                    ckpts / "kinematic_posereg_cross_subject.pt", xs_rfc,
                                    ckpts / "policy_ours_rfc_vio.pt")
    assert trained == held_out | {"ours_rfc": "cross_subject_split",
                                  "ground_truth_policy": "split"}
    run["meta"] |= {"rfc": str(xs_rfc), "imitation": "imitation.pt",
                    "models_trained_on": trained}
    text = tables.format_results(single)
    assert f"ours_rfc `{xs_rfc}`, ground_truth_policy `imitation.pt`" in text
    assert "ground_truth_policy on `split`" in text


def test_the_kinematic_rows_are_evaluate_kinematics_numbers(evaluated, sample_data):
    """One code path for the regressor's poses: the benchmark's poseReg and poseReg_vio rows
    are `ego_pose evaluate-kinematic`'s model and model_vio on the same takes."""
    from ego_pose_ros.evaluation.evaluate_kinematic import evaluate_kinematic

    _, result = evaluated
    kin = evaluate_kinematic(sample_data, None, "all")
    for bench_name, kin_name in (("poseReg", "model"), ("poseReg_vio", "model_vio")):
        for action in ("sit", "push"):
            for k in ("E_root", "E_joint", "E_mpjpe"):
                assert result[bench_name][action][k] == pytest.approx(
                    kin[kin_name][action][k], rel=1e-9), (bench_name, action, k)
