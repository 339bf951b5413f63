"""`ego_pose generate` end to end: recordings, manifest, splits, resume, determinism, faults."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from ego_pose_ros import recording as rec
from ego_pose_ros.dataset import generate as G
from ego_pose_ros.dataset.inspect import inspect_recording
from ego_pose_ros.dataset.record import stamp_ns
from ego_pose_ros.dataset.reader import iter_takes, read_take, take_paths
from ego_pose_ros.dataset.takes import TAKE_FRAMES
from ego_pose_ros.humanoid.model import cmu_dir
from ego_pose_ros.recording import iter_images

EGO_POSE = Path(sys.executable).parent / "ego_pose"


def config(out, takes=4, seed=11, **kw) -> G.GenerateConfig:
    return G.GenerateConfig(bvh_dir=str(cmu_dir()), out=str(out), takes=takes, seed=seed, **kw)


@pytest.fixture(scope="module")
def dataset(small_dataset):
    return small_dataset


def test_manifest_describes_every_take(dataset):
    out, manifest = dataset
    takes = manifest["takes"]
    assert [t["action"] for t in takes] == ["sit", "push", "avoid", "walk"]
    for t in takes:
        assert (out / t["path"] / "metadata.yaml").is_file()
        assert set(t) >= {"id", "action", "subject", "source_clips", "split",
                          "cross_subject_split", "synthetic_ranges", "objects", "seed", "frames"}
        assert all(c.startswith(t["subject"] + "_") for c in t["source_clips"])
    assert takes[0]["synthetic_ranges"] and not takes[3]["synthetic_ranges"]
    assert {"03_01.bvh", "03_02.bvh", "07_12.bvh"} == set(manifest["excluded_clips"])
    on_disk = json.loads((out / "manifest.json").read_text())
    assert on_disk["takes"] == takes


def test_recordings_read_back_as_arrays(dataset, layout):
    out, manifest = dataset
    for take, meta in zip(iter_takes(out, layout, split=None), manifest["takes"]):
        assert take.num_frames == meta["frames"] and take.action == meta["action"]
        assert take.images.shape == (meta["frames"], 120, 160, 3)
        assert take.qpos.shape == (meta["frames"], layout.nq) and np.isfinite(take.qpos).all()
        np.testing.assert_allclose(np.linalg.norm(take.qpos[:, 3:7], axis=1), 1.0, atol=1e-6)
        assert np.diff(take.stamps_ns).min() == np.diff(take.stamps_ns).max() or np.ptp(
            np.diff(take.stamps_ns)) <= 1  # 30 fps
        assert take.camera["width"] == 160 and take.camera["K"][0, 0] == pytest.approx(71.5,
                                                                                    abs=0.1)
        drift = np.linalg.norm(take.vio_position - take.head_position, axis=1)
        assert 0.0 < drift.max() < 0.1  # VIO is noisy but close
        assert set(take.objects) == {o["name"] for o in meta["objects"]}
        assert take.synthetic.sum() == sum(b - a + 1 for a, b in meta["synthetic_ranges"])


def test_every_ground_truth_message_shares_its_image_stamp(dataset):
    out, manifest = dataset
    path = out / manifest["takes"][1]["path"]
    stamps: dict[str, list[int]] = {}
    for topic, stamp, _ in rec.iter_messages(path):
        stamps.setdefault(topic, []).append(stamp)
    images = stamps[rec.IMAGE_COMPRESSED]
    for topic in (rec.GT_JOINTS, rec.GT_ROOT, rec.GT_HEAD, rec.VIO, rec.CAMERA_INFO,
                  rec.gt_object_topic("box")):
        assert stamps[topic] == images, topic
    assert len(stamps[rec.TAKE_INFO]) == 1


def test_an_mcap_reader_plays_the_recording(dataset):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out, manifest = dataset
    mcap_file = next((out / manifest["takes"][0]["path"]).glob("*.mcap"))
    with mcap_file.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        counts: dict[str, int] = {}
        for _, channel, _, msg in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == rec.TAKE_INFO:
                assert json.loads(msg.data)["action"] == "sit"
    assert counts[rec.IMAGE_COMPRESSED] == manifest["takes"][0]["frames"]
    assert counts["/gt/objects/chair/pose"] == manifest["takes"][0]["frames"]


def test_the_camera_shows_the_objects_markers(dataset, tmp_path):
    out, manifest = dataset
    for meta in manifest["takes"][:3]:
        report = inspect_recording(out / meta["path"], [0, 40], tmp_path)
        ids = {o["marker_id"] for o in meta["objects"]}
        assert ids & {int(k) for k in report["marker_detections"]}, meta["id"]
        assert len(report["pngs"]) == 2 and all(Path(p).stat().st_size > 1000
                                                for p in report["pngs"])


def test_images_stream_one_at_a_time(dataset):
    out, manifest = dataset
    stream = iter_images(out / manifest["takes"][3]["path"])
    stamp, image = next(stream)
    assert stamp == stamp_ns(0) and image.shape == (120, 160, 3)
    assert image.std() > 10  # floor and walls, not a blank frame


def test_splits_are_deterministic_by_subject_and_by_take():
    usable = {"02": ["02_01"] * 2, "07": ["07_01"] * 11, "08": ["08_01"] * 11}
    a = G.plan(config("x", takes=200, seed=1), usable)
    b = G.plan(config("y", takes=200, seed=1), usable)
    assert a == b
    for subject in usable:
        mine = [t for t in a if t["subject"] == subject]
        test = sum(t["split"] == "test" for t in mine)
        assert test == len(mine) // G.TEST_EVERY  # 80/20 within the subject
        assert {t["cross_subject_split"] for t in mine} == {
            "test" if subject in G.CROSS_SUBJECT_TEST else "train"}
    assert G.plan(config("z", takes=200, seed=2), usable) != a


def test_rerun_resumes_and_the_seed_reproduces_the_ground_truth(dataset, tmp_path, layout):
    out, manifest = dataset
    again = G.generate(config(out), progress=False)  # nothing left to do
    assert [t["bytes"] for t in again["takes"]] == [t["bytes"] for t in manifest["takes"]]
    copy = tmp_path / "copy"
    G.generate(config(copy, takes=1), progress=False)  # same seed: take 0 again
    a = read_take(out / "take_0000", layout, images=False)
    b = read_take(copy / "take_0000", layout, images=False)
    np.testing.assert_array_equal(a.qpos, b.qpos)
    np.testing.assert_array_equal(a.vio_position, b.vio_position)
    assert a.info == b.info


def test_a_crash_leaves_no_half_recording_and_a_rerun_finishes(tmp_path, monkeypatch, layout):
    out = tmp_path / "crash"
    real = rec.RecordingWriter.write_image
    calls = {"n": 0}

    def crash_in_second_take(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == TAKE_FRAMES + 50:
            raise KeyboardInterrupt  # Ctrl-C at frame 50 of take 1
        return real(self, *args, **kwargs)

    monkeypatch.setattr(rec.RecordingWriter, "write_image", crash_in_second_take)
    with pytest.raises(KeyboardInterrupt):
        G.generate(config(out, takes=2, seed=5, actions=("walk",)), progress=False)
    assert (out / "take_0000").is_dir()
    assert not (out / "take_0001").exists() and not list(out.glob("*.partial"))
    pending = json.loads((out / "manifest.json").read_text())["takes"]
    assert pending[1]["status"] == "pending" and "bytes" in pending[0]
    monkeypatch.setattr(rec.RecordingWriter, "write_image", real)
    done = G.generate(config(out, takes=2, seed=5, actions=("walk",)), progress=False)
    assert all("bytes" in t for t in done["takes"])
    assert len(take_paths(out, split=None)) == 2
    assert read_take(out / "take_0001", layout, images=False).num_frames == TAKE_FRAMES


def test_bad_input_is_refused_with_a_reason(tmp_path, dataset):
    out, _ = dataset
    with pytest.raises(G.GenerateError, match="expected a folder of BVH files"):
        G.generate(G.GenerateConfig(str(tmp_path / "absent"), str(tmp_path / "o"), 1, 0))
    (tmp_path / "empty").mkdir()
    with pytest.raises(G.GenerateError, match=r"expected BVH files \(\*\.bvh\), found none"):
        G.generate(G.GenerateConfig(str(tmp_path / "empty"), str(tmp_path / "o"), 1, 0))
    with pytest.raises(G.GenerateError, match="holds a different data set"):
        G.generate(config(out, seed=12), progress=False)
    bad = tmp_path / "bvh"
    shutil.copytree(cmu_dir(), bad)
    (bad / "09_01.bvh").write_text("HIERARCHY\nROOT hip\n")
    with pytest.raises(G.GenerateError, match="09_01.bvh"):
        G.generate(G.GenerateConfig(str(bad), str(tmp_path / "o2"), 1, 0), progress=False)
