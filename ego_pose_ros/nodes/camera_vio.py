"""camera_vio_node: camera images + VIO odometry -> optical flow and the head pose, per image.

Subscribes (sensor-data QoS):
  /camera/image_raw (sensor_msgs/Image: rgb8, bgr8, mono8) and
  /camera/image_raw/compressed (sensor_msgs/CompressedImage: jpeg, png): whichever arrives
  /vio/odometry (nav_msgs/Odometry, world <- camera)
  (not /camera/camera_info: flow is measured in image pixels and needs no intrinsics; taking
  one CameraInfo per image only cost the node CPU)
Publishes, stamped with the image's stamp:
  /ego/flow (sensor_msgs/Image 32FC2: flow from the previous image, pixels, on a grid of
            flow_cell x flow_cell pixel cells; frame head_camera)  [reliable]
  /ego/head/pose (geometry_msgs/PoseStamped: the VIO camera pose at the image time, world,
            ROS optical axes)  [reliable]
  /diagnostics
Parameters:
  flow_cell (int, 4)          pixels per flow cell
  max_vio_gap_s (double, 0.1) interpolate VIO only between samples this close to the image
  vio_wait_s (double, 0.5)    how long an image may wait for the VIO that covers it
  reliable_input (bool, false)  subscribe reliable (qos.REPLAY_SENSOR) instead of
                              sensor-data QoS: for replaying a recording with a player that
                              publishes reliable (``ego_pose run``), so no frame is lost;
                              a best-effort camera driver does not match it
  camera_from_vio (double[7], identity)  the camera's optical frame in the frame VIO
                              reports (x y z in m, then qw qx qy qz): VIO systems report
                              their IMU or body frame; the head pose published is VIO's pose
                              composed with it. Identity: VIO reports the camera itself (as
                              the recordings do)
  threads (int, 1)            OpenCV threads (decoding and flow of one small image: one is
                              fastest, docs/PERFORMANCE.md)
  max_stamp_lead_s (float, 10.0)  an image stamped more than this after the latest VIO, or
                              a VIO message this far after the previous one, is skipped as
                              mis-stamped
Images are processed in stamp order; an image older than the last one processed, or one
whose VIO never arrives, is skipped with a warning. A malformed message (one that does not
decode, a size other than the stream's first image, more than MAX_IMAGE_SIDE pixels a side,
a non-unit quaternion, a stamp too far ahead) is counted, logged and skipped; the node keeps
running. Frames missing from the stream (a gap of k typical stamp steps: k - 1) are counted
(/diagnostics ``missing``). VIO that goes back in time for RESYNC_AFTER messages in a row
(a restarted VIO system) is followed from there. At most MAX_WAITING images wait for their
VIO.
"""

from __future__ import annotations

import sys
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CompressedImage, Image

from ego_pose_ros.geometry import compose
from ego_pose_ros.kinematic.flow import FlowExtractor
from ego_pose_ros.ros import convert, qos
from ego_pose_ros.ros.diagnostics import Diagnostics
from ego_pose_ros.ros.node import PipelineNode
from ego_pose_ros.ros.params import declare
from ego_pose_ros.ros.spin import spin_node
from ego_pose_ros.ros.sync import PoseBuffer

MAX_WAITING = 64  # images waiting for their VIO (2 s at 30 Hz); the oldest goes first
RESYNC_AFTER = 30  # VIO messages older than the latest, in a row, before the buffer restarts


@dataclass(frozen=True)
class Params:
    flow_cell: int = 4
    max_vio_gap_s: float = 0.1
    vio_wait_s: float = 0.5
    reliable_input: bool = False
    threads: int = 1
    camera_from_vio: tuple = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    max_stamp_lead_s: float = 10.0

    def validate(self) -> str | None:
        x = self.camera_from_vio
        if len(x) != 7 or not all(isinstance(v, (int, float)) and np.isfinite(v) for v in x) \
                or np.linalg.norm(x[3:]) < 1e-6:
            return (f"camera_from_vio must be 7 finite numbers, x y z (m) and a non-zero "
                    f"quaternion qw qx qy qz, found {list(x)}")
        if self.threads < 1:
            return f"threads must be >= 1, found {self.threads}"
        if self.flow_cell < 1:
            return f"flow_cell must be >= 1 pixel, found {self.flow_cell}"
        if self.max_stamp_lead_s <= 0.0:
            return f"max_stamp_lead_s must be > 0, found {self.max_stamp_lead_s}"
        if self.max_vio_gap_s <= 0.0 or self.vio_wait_s < 0.0:
            return (f"max_vio_gap_s must be > 0 and vio_wait_s >= 0, found "
                    f"{self.max_vio_gap_s} and {self.vio_wait_s}")
        return None


class CameraVioNode(PipelineNode):
    def __init__(self):
        super().__init__("camera_vio_node")
        self.params = declare(self, Params)
        cv2.setNumThreads(self.params.threads)
        self.flow = FlowExtractor(self.params.flow_cell)
        x = np.asarray(self.params.camera_from_vio, float)
        self.extrinsic = (x[:3], x[3:] / np.linalg.norm(x[3:]))  # the camera in VIO's frame
        self.vio = PoseBuffer()
        self.lead_ns = int(self.params.max_stamp_lead_s * 1e9)  # further ahead: mis-stamped
        self.waiting: deque = deque()  # (stamp_ns, frame_id, rgb) waiting for their VIO
        self.last_image_ns = -1
        self.image_shape: tuple | None = None  # the stream's, from its first image
        self.vio_behind = 0  # VIO messages in a row older than the latest
        self.intervals: deque = deque(maxlen=30)  # the last stamp steps between images
        self.last_arrival_ns = -1  # the stamp of the last image taken in
        self.counts = {"images": 0, "published": 0, "skipped": 0, "malformed": 0,
                       "no_vio": 0, "missing": 0}
        self.diag = Diagnostics(self)
        self.flow_pub = self.create_publisher(Image, "ego/flow", qos.PIPELINE)
        self.head_pub = self.create_publisher(PoseStamped, "ego/head/pose", qos.PIPELINE)
        sensor = qos.REPLAY_SENSOR if self.params.reliable_input else qos.SENSOR
        self.create_subscription(Image, "camera/image_raw", self.on_image, sensor)
        self.create_subscription(CompressedImage, "camera/image_raw/compressed",
                                 self.on_image, sensor)
        self.create_subscription(Odometry, "vio/odometry", self.on_vio, sensor)
        self.create_timer(0.05, self.expire)

    def _malformed(self, what: str, exc: Exception) -> None:
        self.counts["malformed"] += 1
        self.diag.skipped(what, exc)

    def on_vio(self, msg: Odometry) -> None:
        try:
            odo = convert.odometry_to_arrays(msg)
        except convert.ConversionError as exc:
            self._malformed("VIO odometry", exc)
            return
        stamp, latest = convert.stamp_to_ns(msg.header.stamp), self.vio.latest_ns
        if latest is not None and stamp > latest + self.lead_ns:
            self._malformed("VIO odometry", ValueError(
                f"stamp {stamp} is {(stamp - latest) / 1e9:.1f} s after the previous VIO "
                f"({latest}), more than max_stamp_lead_s"))
            return
        if not self.vio.add(stamp, odo["position"], odo["quat_wxyz"]):
            self.vio_behind += 1
            if self.vio_behind < RESYNC_AFTER:
                self.get_logger().warning("VIO stamp not after the previous one: ignored",
                                          throttle_duration_sec=2.0)
                return
            self.get_logger().warning(f"VIO went back in time for {RESYNC_AFTER} messages "
                                      f"(to {stamp}, from {latest}): following it from here")
            self.vio = PoseBuffer()
            self.vio.add(stamp, odo["position"], odo["quat_wxyz"])
            self.last_image_ns = self.last_arrival_ns = -1
        self.vio_behind = 0
        self.drain()

    def on_image(self, msg) -> None:
        self.counts["images"] += 1
        try:
            rgb = convert.image_to_rgb(msg)
        except convert.ConversionError as exc:
            self._malformed("image", exc)
            return
        if self.image_shape is None:
            self.image_shape = rgb.shape
        elif rgb.shape != self.image_shape:
            h, w = self.image_shape[:2]
            self._malformed("image", ValueError(
                f"expected {w} x {h} (the stream's first image), found {rgb.shape[1]} x "
                f"{rgb.shape[0]}"))
            return
        stamp = convert.stamp_to_ns(msg.header.stamp)
        latest = self.vio.latest_ns
        if latest is not None and stamp > latest + self.lead_ns:
            self._malformed("image", ValueError(
                f"stamp {stamp} is {(stamp - latest) / 1e9:.1f} s after the latest VIO "
                f"({latest}), more than max_stamp_lead_s"))
            return
        if stamp <= self.last_image_ns or any(s == stamp for s, _, _ in self.waiting):
            self.counts["skipped"] += 1
            self.get_logger().warning(f"image stamp {stamp} is not after the last one: "
                                      "skipped (out of order or duplicate)",
                                      throttle_duration_sec=2.0)
            return
        self.count_missing(stamp)
        self.waiting.append((stamp, msg.header.frame_id or "head_camera", rgb))
        while len(self.waiting) > MAX_WAITING:
            self._no_vio(self.waiting.popleft()[0])
        self.drain()

    def count_missing(self, stamp: int) -> None:
        """Frames that never arrived (a best-effort link dropped them, or the camera did):
        a step between two images' stamps of k typical steps (the median of the last ones)
        means k - 1 missing."""
        previous, self.last_arrival_ns = self.last_arrival_ns, stamp
        if previous < 0:
            return
        step = stamp - previous
        if len(self.intervals) >= 5:
            typical = float(np.median(self.intervals))
            if step > 1.5 * typical:
                self.counts["missing"] += int(round(step / typical)) - 1
        self.intervals.append(step)

    def drain(self) -> None:
        gap = int(self.params.max_vio_gap_s * 1e9)
        while self.waiting:
            stamp, frame_id, rgb = self.waiting[0]
            pose = self.vio.at(stamp, gap)
            if pose is None:
                latest = self.vio.latest_ns
                if latest is not None and stamp > latest + self.lead_ns:
                    self.waiting.popleft()  # came before any VIO, far ahead of it
                    self._malformed("image", ValueError(
                        f"stamp {stamp} is more than max_stamp_lead_s after the VIO"))
                    continue
                if latest is not None and latest > stamp + gap:
                    self.waiting.popleft()  # VIO has moved past it: it will never be covered
                    self._no_vio(stamp)
                    continue
                return  # wait for VIO to catch up
            self.waiting.popleft()
            self.publish(stamp, frame_id, rgb, pose)

    def expire(self) -> None:
        """Images that waited longer than vio_wait_s for their VIO are given up; the counts
        go to /diagnostics."""
        if self.waiting:
            newest = self.waiting[-1][0]
            while self.waiting and newest - self.waiting[0][0] > self.params.vio_wait_s * 1e9:
                stamp, _, _ = self.waiting.popleft()
                self._no_vio(stamp)
        self.diag.values.update(self.counts)

    def _no_vio(self, stamp: int) -> None:
        self.counts["no_vio"] += 1
        self.get_logger().warning(f"no VIO covers the image at {stamp}: skipped",
                                  throttle_duration_sec=2.0)

    def publish(self, stamp: int, frame_id: str, rgb: np.ndarray, pose) -> None:
        try:
            grid = self.flow.step(rgb)
        except ValueError as exc:
            self._malformed("image for optical flow", exc)
            return
        self.last_image_ns = stamp
        self.flow_pub.publish(convert.array_to_float_image(grid.transpose(1, 2, 0), stamp,
                                                           frame_id))
        position, quat = compose(pose[0], pose[1], self.extrinsic[0], self.extrinsic[1])
        self.head_pub.publish(convert.pose_stamped(position, quat, stamp, "world"))
        self.counts["published"] += 1


def main(argv: list[str] | None = None) -> int:
    return spin_node(CameraVioNode, "camera_vio_node", argv)


if __name__ == "__main__":
    sys.exit(main())
