# ros2 run ego_pose_ros object_pose_node --ros-args --params-file config/object_pose_node.yaml
/**/object_pose_node:
  ros__parameters:
    passthrough: false
    objects_file: ""
    threads: 1
