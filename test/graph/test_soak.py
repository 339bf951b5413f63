"""`ego_pose soak`, short: the looped sample crosses its passes through the whole graph, and
the report has each node's memory and latency and each minute's figures."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from ego_pose_ros.evaluation.soak import slope_per_min, soak
from processes import leftover_nodes

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "samples" / "take_0000"


def test_a_short_soak_loops_the_sample_through_the_graph(tmp_path):
    r = soak(0.4, 1.0, SAMPLE, tmp_path, log=lambda *a: None)
    one_pass = 202  # the sample's frames
    assert r["frames_out"] > one_pass, r  # the estimates go on across the loop's passes
    assert r["drops"] <= 0.05 * r["frames_in"], r
    assert set(r["nodes"]) == {"bag_player", "camera_vio_node", "kinematic_node",
                               "object_pose_node", "physics_policy_node"}
    for name in ("camera_vio_node", "kinematic_node", "physics_policy_node"):
        lat = r["nodes"][name]["latency_ms"]
        assert 0 < lat["p50"] <= lat["p95"] <= lat["p99"], (name, lat)
        assert r["nodes"][name]["frames_out"] >= r["frames_out"] - 5, (name, r["nodes"][name])
    assert r["nodes"]["object_pose_node"]["latency_ms"] is None  # no per-frame output
    assert all(n["rss_start_mb"] > 10 and n["exit_code"] == 0 for n in r["nodes"].values())
    minute, = r["per_minute"]
    assert minute["frames_out"] == r["frames_out"] and minute["frames_in"] == r["frames_in"]
    assert not leftover_nodes()


def test_the_soak_cli_refuses_a_bad_duration():
    exe = Path(sys.executable).parent / "ego_pose"
    p = subprocess.run([str(exe), "soak", "--minutes", "0"], capture_output=True, text=True)
    assert p.returncode == 2 and "expected minutes > 0" in p.stderr


def test_memory_slope_is_a_least_squares_line():
    import numpy as np

    t = np.arange(0.0, 600.0, 2.0)
    assert abs(slope_per_min(t, 100.0 + 0.5 * t / 60.0) - 0.5) < 1e-9
    assert slope_per_min(t[:2], t[:2]) is None
