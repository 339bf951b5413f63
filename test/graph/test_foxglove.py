"""`ego_pose run --foxglove`: a WebSocket client subscribes to the live skeleton and gets it."""

from __future__ import annotations

import json
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

websockets = pytest.importorskip("websockets.sync.client")

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "samples" / "take_0001"
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def connect(url: str, deadline: float):
    while True:
        try:
            return websockets.connect(url, subprotocols=SUBPROTOCOLS, open_timeout=2)
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def test_a_foxglove_client_receives_the_live_skeleton(tmp_path):
    from rosbags.typesys import Stores, get_typestore

    port = free_port()
    exe = Path(sys.executable).parent / "ego_pose"
    run = subprocess.Popen([str(exe), "run", "--bag", str(SAMPLE), "--out", str(tmp_path),
                            "--rate", "1", "--no-video", "--foxglove", str(port)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    skeletons = []
    try:
        with connect(f"ws://127.0.0.1:{port}", time.monotonic() + 60) as ws:
            channels = {}
            deadline = time.monotonic() + 120
            while "/ego/pose/skeleton" not in channels and time.monotonic() < deadline:
                msg = ws.recv(timeout=30)
                if isinstance(msg, str):
                    body = json.loads(msg)
                    if body.get("op") == "advertise":
                        channels.update({c["topic"]: c for c in body["channels"]})
            channel = channels["/ego/pose/skeleton"]
            assert channel["encoding"] == "cdr" and channel["schemaEncoding"] == "ros2msg"
            assert channel["schemaName"] == "visualization_msgs/msg/MarkerArray"
            ws.send(json.dumps({"op": "subscribe",
                                "subscriptions": [{"id": 7, "channelId": channel["id"]}]}))
            while len(skeletons) < 20 and time.monotonic() < deadline:
                msg = ws.recv(timeout=30)
                if isinstance(msg, bytes) and msg[0] == 1:  # message data
                    sub, stamp = struct.unpack_from("<IQ", msg, 1)
                    assert sub == 7
                    skeletons.append((stamp, msg[13:]))
    finally:
        out, err = run.communicate(timeout=300)
    assert run.returncode == 0, err[-2000:]
    assert len(skeletons) >= 20
    store = get_typestore(Stores.ROS2_JAZZY)
    markers = store.deserialize_cdr(skeletons[-1][1], "visualization_msgs/msg/MarkerArray")
    joints, bones = markers.markers
    assert len(joints.points) == 19 and len(bones.points) == 2 * 18  # 19 bodies, 18 bones
    from ego_pose_ros.recording import read_recording

    images = set(read_recording(SAMPLE, images=False).image_stamps_ns.tolist())
    assert {stamp for stamp, _ in skeletons} <= images  # each at its image's stamp
    assert f"ws://127.0.0.1:{port}" in out


def test_the_layout_names_only_topics_the_live_server_and_the_recording_carry():
    import re

    from ego_pose_ros.graph import ESTIMATE_TOPICS
    from ego_pose_ros.nodes.recorder import _matches
    from ego_pose_ros.ros.foxglove_live import LIVE_TOPICS

    layout = json.loads((SAMPLE.parents[2] / "docs" / "foxglove_layout.json").read_text())
    panels = layout["configById"]
    named = set(panels["3D!ego_pose"]["topics"])
    for key, panel in panels.items():
        for path in panel.get("paths", []):
            named.add(re.match(r"(/[^.]+)", path["value"]).group(1))
        if "topicPath" in panel:
            named.add(panel["topicPath"])
    assert named <= set(LIVE_TOPICS)
    assert all(_matches(t, list(ESTIMATE_TOPICS)) for t in named)  # estimate.mcap has them
    # every panel the layout tree names is configured
    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])
    assert set(leaves(layout["layout"])) == set(panels)
