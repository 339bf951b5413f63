# ros2 run ego_pose_ros kinematic_node --ros-args --params-file config/kinematic_node.yaml
# checkpoint: empty for the shipped ego_pose_ros/checkpoints/kinematic_posereg.pt
kinematic_node:
  ros__parameters:
    checkpoint: ""
    threads: 1
