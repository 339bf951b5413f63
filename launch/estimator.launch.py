"""ros2 launch ego_pose_ros estimator.launch.py [bag:=PATH] [namespace:=NS] [policy:=CKPT]
                                             [rate:=R] [record:=DIR] [objects:=YAML]
                                             [adapt:=true] [passes:=N]

The estimator's graph (ego_pose_ros/graph.py, the description `ego_pose run` starts too):
camera_vio_node, kinematic_node, object_pose_node and physics_policy_node; with ``bag``, a
bag_player replaying that recording (rate 0: as fast as the graph keeps up); without it, live:
the estimator on the sensor-data QoS of a camera driver and a VIO node. ``record``: a recorder
writing the estimates to that folder (it must not exist). ``namespace``: every node in it
(their topic names are relative). ``policy``: the physics node's checkpoint (default: the
shipped one). ``objects``: the object catalog (config/objects.yaml) where no /take/info
describes the objects, as on a live headset. ``adapt``: the physics node adapts its policy
online (a worker process fine-tuning on a sliding window). ``passes``: play the recording
that many times in a row.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from ego_pose_ros.graph import graph

ARGUMENTS = {
    "bag": ("", "a recording to replay (empty: live input)"),
    "namespace": ("", "namespace of every node (empty: none)"),
    "policy": ("", "physics policy checkpoint (empty: the shipped one)"),
    "rate": ("1.0", "playback rate of the recording (0: as fast as the graph keeps up)"),
    "record": ("", "folder to record the estimates to (empty: no recording)"),
    "objects": ("", "object catalog YAML, for input without /take/info (empty: none)"),
    "adapt": ("false", "adapt the policy online (physics_policy_node adapt)"),
    "passes": ("1", "times the recording is played in a row"),
}


def nodes(context):
    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    namespace = arg("namespace").strip("/")
    specs = graph(bag=arg("bag") or None, policy=arg("policy") or None,
                  rate=float(arg("rate")), record=arg("record") or None,
                  objects=arg("objects") or None,
                  adapt=arg("adapt").lower() in ("true", "1"), passes=int(arg("passes")))
    return [Node(package="ego_pose_ros", executable=spec.name, name=spec.name,
                 namespace=f"/{namespace}" if namespace else None,
                 parameters=[spec.parameters], remappings=list(spec.remappings),
                 output="screen")
            for spec in specs]


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, (default, text) in ARGUMENTS.items()]
        + [OpaqueFunction(function=nodes)])
