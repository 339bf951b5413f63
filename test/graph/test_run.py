"""`ego_pose run`: the whole graph as separate processes on a sample recording, headless."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from processes import leftover_nodes

from ego_pose_ros import graph as G
from ego_pose_ros.evaluation import run as R
from ego_pose_ros.evaluation import video as V

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "samples" / "take_0001"
LOOSE_MPJPE_MM = 1500.0  # PoseReg dead-reckons and the humanoid falls now and then: loose


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    # paced by the graph's output (rate 0), as `ego_pose bench` replays: every frame is
    # estimated however busy the machine is. At a fixed 1x a machine running a fine-tuning job
    # beside the tests dropped 18 of 180 frames for want of CPU (the real-time replay itself is
    # covered by test_bag_player and test_faults' killed-node run).
    summary = R.run(SAMPLE, out, rate=0.0, render=True)
    return out, summary


def test_every_node_exits_0_and_none_is_left(result):
    out, summary = result
    assert set(summary["exit_codes"]) == {"bag_player", "recorder", *R.NODES}
    assert all(code == 0 for code in summary["exit_codes"].values()), summary["exit_codes"]
    assert not leftover_nodes()


def test_an_estimate_for_almost_every_image_at_its_stamp(result):
    from ego_pose_ros.humanoid.layout import JointLayout
    from ego_pose_ros.humanoid.model import load_model
    from ego_pose_ros.recording import read_recording

    out, summary = result
    assert summary["frames_out"] >= 0.98 * summary["frames_in"], summary
    layout = JointLayout.from_model(load_model())
    estimate = R.read_estimate(out / "estimate.mcap", layout)
    truth = read_recording(SAMPLE, images=False)
    assert set(estimate) <= set(truth.image_stamps_ns.tolist())
    q = np.stack(list(estimate.values()))
    assert np.isfinite(q).all()


def test_the_estimate_records_the_estimates_and_not_the_features(result):
    from ego_pose_ros.recording import list_topics

    out, _ = result
    recorded = set(list_topics(out / "estimate.mcap"))
    assert {"/ego/head/pose", "/ego/kinematic/joint_states", "/ego/kinematic/root",
            "/ego/pose/joint_states", "/ego/pose/root", "/ego/pose/bodies",
            "/ego/pose/skeleton", "/diagnostics"} <= recorded, recorded
    assert any(t.startswith("/ego/objects/") for t in recorded), recorded
    assert not recorded & set(G.FEATURE_TOPICS)  # only with record_features


def test_metrics_json_and_video(result):
    out, summary = result
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"push", "overall"}
    for row in metrics.values():
        assert set(row) >= {"E_root", "E_joint", "E_vel", "A_accel", "E_mpjpe", "frames_in",
                            "frames_out", "fall_resets", "failsafe_resets"}
        assert row["E_mpjpe"] < LOOSE_MPJPE_MM and row["fall_resets"] >= 0
        assert row["failsafe_resets"] >= 0
    assert summary["mode"] == "policy"  # the shipped policy checkpoint
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(out / "estimate.mp4"))
    meta = next(reader)
    assert meta["size"] == R.VIDEO_SIZE == (1280, 480)
    first = np.frombuffer(next(reader), np.uint8).reshape(480, 1280, 3)
    band = first[:60, :640]  # each panel's label: white text on a dark band
    assert np.median(band) < 60 and (band > 200).all(axis=2).sum() > 200
    assert 1 + sum(1 for _ in reader) == summary["frames_out"]
    assert V.parse_size("1920x720") == (1920, 720)
    for bad in ("1280", "100x100", "1282x480"):
        with pytest.raises(R.RunError, match="--size"):
            V.parse_size(bad)


def test_run_refuses_a_missing_policy(tmp_path):
    with pytest.raises(R.RunError, match="no such policy checkpoint"):
        R.run(SAMPLE, tmp_path, rate=1.0, policy=str(tmp_path / "none.pt"))


def test_run_cli_refuses_a_bad_recording(tmp_path):
    exe = Path(sys.executable).parent / "ego_pose"
    run = subprocess.run([str(exe), "run", "--bag", str(tmp_path / "none"), "--out",
                          str(tmp_path / "o")], capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and "does not exist" in run.stderr
    assert not leftover_nodes()


def test_as_fast_as_the_graph_keeps_up_drops_no_frame(tmp_path):
    summary = R.run(SAMPLE, tmp_path, rate=0.0, render=False)
    assert all(code == 0 for code in summary["exit_codes"].values()), summary["exit_codes"]
    assert summary["frames_out"] >= 0.98 * summary["frames_in"], summary
    assert summary["realtime_factor"] > 1.0  # faster than the recording, and paced
    # the CPU each process spent on the playback (what `ego_pose bench` divides per frame)
    cpu = summary["cpu_s"]
    assert {"bag_player", "camera_vio_node", "kinematic_node", "object_pose_node",
            "physics_policy_node", "recorder"} <= set(cpu)
    assert all(0 < t < summary["wall_s"] * 2 for t in cpu.values()), cpu


def test_two_graphs_in_two_namespaces_share_a_domain_without_cross_talk(tmp_path):
    """Two wearers on one ROS domain: each graph pushed into its own namespace (every topic
    name is relative), each on its own sample; neither estimate holds the other's frames or
    objects, and each recording is named as if alone."""
    from ego_pose_ros import recording as rec

    exe = Path(sys.executable).parent / "ego_pose"
    domain = R.next_domain()
    samples = {"wearer1": SAMPLE.parent / "take_0000", "wearer2": SAMPLE}  # chair, box
    procs = {ns: subprocess.Popen([str(exe), "run", "--bag", str(bag), "--out",
                                   str(tmp_path / ns), "--rate", "0", "--no-video",
                                   "--namespace", f"/{ns}", "--domain", str(domain)],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for ns, bag in samples.items()}
    outs = {ns: p.communicate(timeout=600) for ns, p in procs.items()}
    for ns, p in procs.items():
        assert p.returncode == 0, outs[ns][1][-2000:]
    objects = {"wearer1": "chair", "wearer2": "box"}
    for ns, bag in samples.items():
        topics = rec.list_topics(tmp_path / ns / "estimate.mcap")
        assert all(t.startswith("/ego/") or t == "/diagnostics" for t in topics), topics
        assert f"/ego/objects/{objects[ns]}/pose" in topics
        other = objects["wearer2" if ns == "wearer1" else "wearer1"]
        assert not any(other in t for t in topics), topics
        table = json.loads((tmp_path / ns / "metrics.json").read_text())
        for row in table.values():  # per action and overall
            # every image of its own sample estimated once, and no other's
            assert 0.98 * row["frames_in"] <= row["frames_out"] <= row["frames_in"], (ns, row)
            assert row["fall_resets"] >= 0  # its own physics node's diagnostics were read
    assert not leftover_nodes()


def test_a_live_stream_with_the_object_catalog(tmp_path):
    """A recording stripped to what a live headset sends (camera, VIO: no /take/info, no
    ground truth), replayed with the object catalog: the estimates come for almost every
    frame and the chair is found and simulated."""
    from faults import as_live

    from ego_pose_ros import recording as rec

    live = as_live(SAMPLE.parent / "take_0000", tmp_path / "live")
    assert not any(t == rec.TAKE_INFO or t.startswith("/gt/") for t in rec.list_topics(live))
    catalog = Path(__file__).resolve().parents[2] / "config" / "objects.yaml"
    summary = R.run(live, tmp_path / "out", rate=0.0, render=False, objects=str(catalog))
    assert summary["frames_out"] >= 0.95 * summary["frames_in"], summary
    topics = rec.list_topics(tmp_path / "out" / "estimate.mcap")
    assert "/ego/objects/chair/pose" in topics and "/ego/sim/objects/chair/pose" in topics
    with pytest.raises(ValueError, match="expected a list of objects"):
        bad = tmp_path / "bad.yaml"
        bad.write_text("objects: 3\n")
        R.run(live, tmp_path / "out2", rate=0.0, render=False, objects=str(bad))


def test_live_mode_estimates_a_headset_stream_until_ctrl_c(tmp_path):
    """`ego_pose run --live`: the estimator alone, waiting for a headset; a player plays what
    a headset sends (camera and VIO, best effort as a driver publishes; no /take/info, no
    ground truth) into its domain; Ctrl-C stops it with the recording closed."""
    import signal

    from faults import as_live
    from processes import start, wait_exit

    from ego_pose_ros import recording as rec

    live = as_live(SAMPLE.parent / "take_0000", tmp_path / "live")
    catalog = Path(__file__).resolve().parents[2] / "config" / "objects.yaml"
    domain = R.next_domain()
    exe = Path(sys.executable).parent / "ego_pose"
    run = subprocess.Popen([str(exe), "run", "--live", "--record", "--objects", str(catalog),
                            "--domain", str(domain), "--out", str(tmp_path / "out")],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in run.stdout:
            if "the graph is up" in line:
                break
        assert run.poll() is None, run.stderr.read()
        player = start("bag_player", domain, "-p", f"bag:={live}", "-p", "rate:=1.0",
                       "-p", "publish_clock:=false", "-p", "start_delay:=1.0", "-p",
                       "wait_for_subscribers:=/camera/image_raw/compressed,/vio/odometry")
        code, err = wait_exit(player, 120)
        assert code == 0, err
        time.sleep(2.0)  # the last frames through the graph
    finally:
        run.send_signal(signal.SIGINT)
        out, err = run.communicate(timeout=60)
    assert run.returncode == 0, err[-2000:]
    summary = json.loads((tmp_path / "out" / "live.json").read_text())
    assert set(summary["exit_codes"].values()) == {0}, summary["exit_codes"]
    frames = len(rec.read_recording(live, images=False).image_stamps_ns)
    counts: dict[str, int] = {}
    estimate = tmp_path / "out" / "estimate.mcap"
    for topic, _, _ in rec.iter_messages(estimate, ["/ego/pose/joint_states",
                                                    "/ego/objects/chair/pose"]):
        counts[topic] = counts.get(topic, 0) + 1
    assert counts["/ego/pose/joint_states"] >= 0.9 * frames, (counts, frames)
    assert counts.get("/ego/objects/chair/pose", 0) > 0
    assert not leftover_nodes()


def test_the_paced_mode_drops_no_frame_on_a_loaded_machine(tmp_path):
    """Paced by the graph's output (rate 0) while another process keeps a core busy: every
    image is estimated (the pacing waits for the graph, however slow it is)."""
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        summary = R.run(SAMPLE, tmp_path, rate=0.0, render=False)
    finally:
        burner.kill()
        burner.wait()
    assert all(code == 0 for code in summary["exit_codes"].values()), summary["exit_codes"]
    assert summary["frames_out"] == summary["frames_in"], summary
