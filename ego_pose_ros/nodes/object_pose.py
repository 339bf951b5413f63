"""object_pose_node: object poses in the world from the ArUco markers the head camera sees.

Subscribes:
  /camera/image_raw, /camera/image_raw/compressed  [sensor-data QoS]
  /camera/camera_info  [sensor-data QoS]
  /ego/head/pose (geometry_msgs/PoseStamped: the camera pose at each image stamp, world)
  /take/info (std_msgs/String, transient-local): the objects and their markers (size, place
      on the object); or, live, the ``objects_file`` catalog (scene/catalog.py)
  /gt/objects/<name>/pose, only with ``passthrough``
Publishes, stamped with the image's stamp  [reliable]:
  /ego/objects/<name>/pose (geometry_msgs/PoseStamped, world): detected markers -> PnP ->
      world with the head pose; fixed objects average their estimates, the box follows its
      latest one; with ``passthrough`` the recording's /gt/objects poses instead
  /diagnostics
Parameters:
  passthrough (bool, false)  republish the recording's object poses instead of detecting
  objects_file (string, "")  the object catalog (YAML, scene/catalog.py: config/objects.yaml),
                             for live input without /take/info: its objects are tracked
                             from the start and /take/info is not needed
  threads (int, 1)           OpenCV threads (decoding and marker detection in one small
                             image: one is fastest, docs/PERFORMANCE.md)
"""

from __future__ import annotations

import sys
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import cv2
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from std_msgs.msg import String

from ego_pose_ros.ros import convert, qos
from ego_pose_ros.ros.diagnostics import Diagnostics
from ego_pose_ros.ros.node import PipelineNode
from ego_pose_ros.ros.params import declare
from ego_pose_ros.scene.catalog import CatalogError, load_catalog, take_info_objects
from ego_pose_ros.ros.spin import spin_node
from ego_pose_ros.scene.markers import MarkerModel, MarkerPoseEstimator, ObjectTracker

PENDING = 30  # images or head poses kept while waiting for their partner


@dataclass(frozen=True)
class Params:
    passthrough: bool = False
    objects_file: str = ""
    threads: int = 1

    def validate(self) -> str | None:
        if self.threads < 1:
            return f"threads must be >= 1, found {self.threads}"
        if self.objects_file and not Path(self.objects_file).is_file():
            return f"objects_file {self.objects_file!r} does not exist"
        return None


class ObjectPoseNode(PipelineNode):
    def __init__(self):
        super().__init__("object_pose_node")
        self.params = declare(self, Params)
        cv2.setNumThreads(self.params.threads)
        self.estimator = None
        self.tracker = None
        self.K = None
        self.images: OrderedDict = OrderedDict()
        self.heads: OrderedDict = OrderedDict()
        self.pubs: dict[str, object] = {}
        self.counts = {"images": 0, "detections": 0, "published": 0, "malformed": 0}
        self.diag = Diagnostics(self)
        if self.params.objects_file:  # a CatalogError stops the node (exit 2) naming why
            self.set_objects(load_catalog(self.params.objects_file))
        self.create_subscription(String, "take/info", self.on_info, qos.LATCHED)
        if not self.params.passthrough:
            self.create_subscription(Image, "camera/image_raw", self.on_image, qos.SENSOR)
            self.create_subscription(CompressedImage, "camera/image_raw/compressed",
                                     self.on_image, qos.SENSOR)
            self.create_subscription(CameraInfo, "camera/camera_info", self.on_camera,
                                     qos.SENSOR)
            self.create_subscription(PoseStamped, "ego/head/pose", self.on_head, qos.PIPELINE)

    def _warn(self, what: str, exc) -> None:
        self.counts["malformed"] += 1
        self.diag.values.update(self.counts)
        self.diag.skipped(what, exc)

    def set_objects(self, objects: list[dict]) -> None:
        if self.estimator is not None:
            return
        try:
            models = [MarkerModel.from_description(o) for o in objects]
        except (KeyError, TypeError, ValueError) as exc:
            self._warn("object description (no marker geometry)", exc)
            return
        self.estimator = MarkerPoseEstimator(models)
        self.tracker = ObjectTracker(models)
        for m in models:
            topic = f"ego/objects/{m.object_name}/pose"
            self.pubs[m.object_name] = self.create_publisher(PoseStamped, topic, qos.PIPELINE)
            if self.params.passthrough:
                self.create_subscription(
                    PoseStamped, f"gt/objects/{m.object_name}/pose",
                    lambda msg, name=m.object_name: self.pubs[name].publish(msg), qos.PIPELINE)
        self.get_logger().info(f"tracking {[m.object_name for m in models]}")

    def on_info(self, msg: String) -> None:
        try:
            objects = take_info_objects(msg.data)
        except CatalogError as exc:
            self._warn("/take/info", exc)
            return
        self.set_objects(objects)

    def on_camera(self, msg: CameraInfo) -> None:
        try:
            self.K = convert.camera_matrix(msg)
        except convert.ConversionError as exc:
            self._warn("CameraInfo", exc)

    def on_image(self, msg) -> None:
        self.counts["images"] += 1
        self._add(self.images, convert.stamp_to_ns(msg.header.stamp), msg)

    def on_head(self, msg: PoseStamped) -> None:
        self._add(self.heads, convert.stamp_to_ns(msg.header.stamp), msg)

    def _add(self, store: OrderedDict, stamp: int, msg) -> None:
        store[stamp] = msg
        while len(store) > PENDING:
            store.popitem(last=False)
        for s in [s for s in self.images if s in self.heads]:
            self.process(s, self.images.pop(s), self.heads.pop(s))

    def process(self, stamp: int, image_msg, head_msg) -> None:
        if self.estimator is None or self.K is None:
            return
        try:
            rgb = convert.image_to_rgb(image_msg)
            cam_pos, cam_quat = convert.pose_to_arrays(head_msg.pose)
        except convert.ConversionError as exc:
            self._warn("image or head pose", exc)
            return
        for name, seen in self.estimator.sightings(rgb, self.K, cam_pos, cam_quat).items():
            self.counts["detections"] += 1
            position, quat = self.tracker.update(name, seen.position, seen.quat_wxyz,
                                                 seen.range_m)
            self.pubs[name].publish(convert.pose_stamped(position, quat, stamp, "world"))
            self.counts["published"] += 1
        self.diag.values.update(self.counts)


def main(argv: list[str] | None = None) -> int:
    return spin_node(ObjectPoseNode, "object_pose_node", argv)


if __name__ == "__main__":
    sys.exit(main())
