"""The estimator's node graph, described once: which nodes run, with which parameters and
remappings. ``ego_pose run`` starts it as processes (evaluation/run.py) and
``launch/estimator.launch.py`` (``ros2 launch ego_pose_ros estimator.launch.py``) builds its
launch description from it, so both start the same graph.

- the estimator: camera_vio_node, kinematic_node, object_pose_node, physics_policy_node;
- with a recording (``bag``): bag_player, and camera_vio_node on the player's reliable replay
  link (``reliable_input``) instead of the sensor-data QoS a live camera and VIO publish with;
- with ``record``: the recorder, writing the estimates (ESTIMATE_TOPICS) there.

No ROS import here: the launch file, the runner and the tests read the same plain data.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ego_pose_ros import recording as rec

ESTIMATOR = ("camera_vio_node", "kinematic_node", "object_pose_node", "physics_policy_node")
ESTIMATE_TOPICS = ("/ego/head/*", "/ego/kinematic/joint_states", "/ego/kinematic/root",
                   "/ego/objects/*", "/ego/pose/*", "/ego/sim/*", "/diagnostics")
FEATURE_TOPICS = ("/ego/flow", "/ego/kinematic/context")
IN_FLIGHT = 2  # rate 0: images ahead of the graph's output
# The graph is up when every subscription exists; each publisher then still has to match
# its subscribers before the first message, which under load takes up to about a second.
MATCH_DELAY_S = 1.5
PACE_TOPIC = "/ego/pose/joint_states"


@dataclass(frozen=True)
class NodeSpec:
    """One node: its executable (also its name), parameters and remappings."""

    name: str
    parameters: dict = field(default_factory=dict)
    remappings: tuple = ()  # (from, to) pairs

    def ros_args(self) -> list[str]:
        """The ``--ros-args`` of ``ros2 run ego_pose_ros <name>`` for this node."""
        out: list[str] = []
        for key, value in self.parameters.items():
            out += ["-p", f"{key}:={format_value(value)}"]
        for a, b in self.remappings:
            out += ["-r", f"{a}:={b}"]
        return out


def format_value(value) -> str:
    """A parameter value as ``-p name:=value`` spells it (YAML: true, 1.0, text)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def estimator(policy: str | Path | None = None, replay: bool = True,
              objects: str | Path | None = None,
              adapt: bool | str | Path = False) -> list[NodeSpec]:
    """The four estimator nodes. ``policy``: the physics node's checkpoint (None: the
    shipped one); ``replay``: fed by bag_player's reliable link, not a live camera;
    ``objects``: the object catalog (scene/catalog.py) for input without /take/info;
    ``adapt``: the physics node adapts its policy online (dynamics/online.py); a path: with
    that fine-tuning YAML for each round."""
    out = []
    for name in ESTIMATOR:
        params: dict = {}
        if name == "camera_vio_node" and replay:
            params["reliable_input"] = True  # the player's replay link
        if name == "physics_policy_node" and policy:
            params["checkpoint"] = str(Path(policy).resolve())
        if name == "physics_policy_node" and adapt:
            params["adapt"] = True
            if isinstance(adapt, (str, Path)):  # a fine-tuning YAML for each round
                params["adapt_config"] = str(Path(adapt).resolve())
        if name in ("object_pose_node", "physics_policy_node") and objects:
            params["objects_file"] = str(Path(objects).resolve())
        out.append(NodeSpec(name, params))
    return out


def recorder(output: str | Path, record_features: bool = False) -> NodeSpec:
    topics = ESTIMATE_TOPICS + (FEATURE_TOPICS if record_features else ())
    return NodeSpec("recorder", {"output": str(output), "topics": ",".join(topics)})


def player(bag: str | Path, bag_topics: dict[str, str], rate: float = 1.0,
           in_flight: int = IN_FLIGHT, record: bool = False,
           record_features: bool = False, passes: int = 1) -> NodeSpec:
    """bag_player on the sensor topics of ``bag`` (``bag_topics``: its topics and types),
    waiting until the camera and VIO and every link of the estimator downstream have their
    subscribers (and the recorder's, with ``record``); rate 0 paces it on the estimates;
    ``passes``: the recording played that many times in a row (its stamps moved on)."""
    images = [t for t in (rec.IMAGE, rec.IMAGE_COMPRESSED) if t in bag_topics]
    inputs = [t for t in (*images, rec.CAMERA_INFO, rec.VIO, rec.TAKE_INFO) if t in bag_topics]
    params: dict = {}
    if rate == 0.0:
        params.update(pace_topic=PACE_TOPIC, max_in_flight=int(in_flight))
    if passes != 1:
        params["passes"] = int(passes)
    rf = int(record and record_features)
    # (the physics node subscribes /ego/kinematic/context with its joint states)
    downstream = {"/ego/flow": 1 + rf, "/ego/head/pose": 3 + int(record),
                  "/ego/kinematic/joint_states": 1 + int(record)}
    if record:
        downstream[PACE_TOPIC] = 1
    wait = images[:1] + [rec.VIO] + [f"{t}:{n}" for t, n in downstream.items()]
    params.update(bag=str(bag), rate=float(rate), reliable_sensors=True, publish_clock=False,
                  topics=",".join(inputs), start_delay=MATCH_DELAY_S,
                  wait_for_subscribers=",".join(wait))
    return NodeSpec("bag_player", params)


def graph(bag: str | Path | None = None, policy: str | Path | None = None, rate: float = 1.0,
          record: str | Path | None = None, record_features: bool = False,
          in_flight: int = IN_FLIGHT, objects: str | Path | None = None,
          adapt: bool | str | Path = False, passes: int = 1) -> list[NodeSpec]:
    """The whole graph: the recorder (with ``record``), the estimator, and the player (with
    ``bag``; none: live, the estimator on the sensor-data QoS of a camera driver and a VIO
    node). ``objects``: the object catalog, where no /take/info describes the objects;
    ``adapt``, ``passes``: see :func:`estimator` and :func:`player`."""
    out = [recorder(record, record_features)] if record else []
    out += estimator(policy, replay=bag is not None, objects=objects, adapt=adapt)
    if bag is not None:
        out.append(player(bag, rec.list_topics(bag), rate, in_flight, record is not None,
                          record_features, passes))
    return out
