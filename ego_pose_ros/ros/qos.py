"""QoS per topic, chosen on purpose (DESIGN.md section 4).

Sensor input (camera, camera info, VIO): best effort, like rclpy's sensor-data profile: a
late frame is worth less than the next one. What the graph derives from it (flow, head pose,
kinematic and physics estimates): reliable, keep last 30, so that no node silently loses a
frame another node produced (a second of frames absorbs a slow start). A recording replayed by
``ego_pose run`` is the exception: every frame of it counts, so the player and camera_vio_node
agree on a reliable sensor link (REPLAY_SENSOR, keep last 60), which loses no frame to a
reader that matched the player late or stalled for a moment at the start. One-off metadata
(/take/info, object sizes): reliable and transient-local, depth 1, so a late subscriber
still gets it.
"""

from __future__ import annotations

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)

SENSOR = qos_profile_sensor_data
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
PIPELINE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=30,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
REPLAY_SENSOR = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=60,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
SENSOR_TOPICS = ("/camera/", "/vio/")
PIPELINE_TOPICS = ("/ego/",)
LATCHED_TOPICS = ("/take/info",)


def for_topic(topic: str, reliable_sensors: bool = False) -> QoSProfile:
    if topic in LATCHED_TOPICS:
        return LATCHED
    if topic.startswith(SENSOR_TOPICS):
        return REPLAY_SENSOR if reliable_sensors else SENSOR
    if topic.startswith(PIPELINE_TOPICS):
        return PIPELINE
    return RELIABLE
