"""Every node starts from its parameter file in config/ (`--ros-args --params-file`)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from processes import Listener, start, stop, wait_exit

CONFIG = Path(__file__).resolve().parents[2] / "config"
NODES = ["camera_vio_node", "kinematic_node", "object_pose_node", "physics_policy_node"]


@pytest.mark.parametrize("node", NODES)
def test_node_runs_on_its_config(node):
    """The node comes up on its file (its first /diagnostics report), and stops cleanly on
    SIGINT once up (a loaded machine takes more than a few seconds to import torch)."""
    from diagnostic_msgs.msg import DiagnosticArray

    domain = 71 + NODES.index(node)
    seen = []
    with Listener(domain) as listener:
        listener.subscribe(DiagnosticArray, "/diagnostics",
                           lambda m: seen.extend(s.name for s in m.status), 10)
        proc = start(node, domain, "--params-file", str(CONFIG / f"{node}.yaml"))
        try:
            listener.spin_until(lambda: f"/{node}" in seen or proc.poll() is not None, 90,
                                f"{node}'s first /diagnostics")
            assert proc.poll() is None  # still running: it took its file
        finally:
            code, err = stop(proc)
    assert code == 0, err


def test_bag_player_and_recorder_configs(tmp_path):
    rec = start("recorder", 76, "--params-file", str(CONFIG / "recorder.yaml"), "-p",
                f"output:={tmp_path / 'rec'}")
    player = start("bag_player", 76, "--params-file", str(CONFIG / "bag_player.yaml"), "-p",
                   f"bag:={CONFIG.parent / 'bags' / 'samples' / 'take_0002'}", "-p", "rate:=0.0")
    code, err = wait_exit(player, 60)
    assert code == 0, err
    code, err = stop(rec)
    assert code == 0 and (tmp_path / "rec" / "metadata.yaml").is_file(), err


def test_invalid_and_wrongly_typed_parameters_are_refused():
    config = str(CONFIG / "camera_vio_node.yaml")
    code, err = wait_exit(start("camera_vio_node", 77, "--params-file", config, "-p",
                                "flow_cell:=0"), 30)
    assert code == 2 and "flow_cell must be >= 1" in err
    code, err = wait_exit(start("camera_vio_node", 78, "--params-file", config, "-p",
                                "max_vio_gap_s:=1"), 30)  # an integer where a double belongs
    assert code == 2 and "max_vio_gap_s" in err


def test_physics_node_modes_and_a_missing_checkpoint(tmp_path):
    config = str(CONFIG / "physics_policy_node.yaml")
    code, err = wait_exit(start("physics_policy_node", 79, "--params-file", config, "-p",
                                f"checkpoint:={tmp_path / 'none.pt'}"), 30)
    assert code == 2 and "no such policy checkpoint" in err
    code, err = wait_exit(start("physics_policy_node", 79, "--params-file", config, "-p",
                                "mode:=learned"), 30)
    assert code == 2 and "mode must be one of" in err
    proc = start("physics_policy_node", 79, "--params-file", config, "-p", "mode:=zero_residual")
    try:
        with pytest.raises(subprocess.TimeoutExpired):
            proc.wait(timeout=6)
    finally:
        code, err = stop(proc)
    assert code == 0, err


def test_library_thread_parameters():
    """The image and regressor nodes run their libraries on one thread unless told otherwise,
    and refuse a count below one."""
    from ego_pose_ros.nodes import camera_vio, kinematic, object_pose

    for module in (camera_vio, kinematic, object_pose):
        assert module.Params().threads == 1
        assert module.Params().validate() is None
        assert module.Params(threads=0).validate() == "threads must be >= 1, found 0"
