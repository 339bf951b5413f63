"""QoS per topic, chosen on purpose (DESIGN.md section 4).

Sensor input (camera, camera info, VIO): best effort, like rclpy's sensor-data profile: a
late frame is worth less than the next one. What the graph derives from it (flow, head pose,
kinematic and physics estimates): reliable, keep last 30, so that no node silently loses a
frame another node produced (a second of frames absorbs a slow start). One-off metadata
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
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
SENSOR_TOPICS = ("/camera/", "/vio/")
PIPELINE_TOPICS = ("/ego/",)
LATCHED_TOPICS = ("/take/info",)


def for_topic(topic: str) -> QoSProfile:
    if topic in LATCHED_TOPICS:
        return LATCHED
    if topic.startswith(SENSOR_TOPICS):
        return SENSOR
    if topic.startswith(PIPELINE_TOPICS):
        return PIPELINE
    return RELIABLE
