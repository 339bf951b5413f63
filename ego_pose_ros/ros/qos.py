"""QoS per topic, chosen on purpose (DESIGN.md section 4).

Sensor input (camera, camera info, VIO, flow): best effort, keep last 10, like rclpy's
sensor-data profile: a late frame is worth less than the next one. Estimates and ground
truth: reliable, keep last 10. One-off metadata (/take/info, object sizes): reliable and
transient-local, depth 1, so a late subscriber still gets it.
"""

from __future__ import annotations

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)

SENSOR = qos_profile_sensor_data
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
SENSOR_TOPICS = ("/camera/", "/vio/", "/ego/flow")
LATCHED_TOPICS = ("/take/info",)


def for_topic(topic: str) -> QoSProfile:
    if topic in LATCHED_TOPICS:
        return LATCHED
    if topic.startswith(SENSOR_TOPICS):
        return SENSOR
    return RELIABLE
