# ros2 run ego_pose_ros kinematic_node --ros-args --params-file config/kinematic_node.yaml
# checkpoint: empty for the shipped ego_pose_ros/checkpoints/kinematic_posereg.pt
# anchor: vio (every pose placed on its frame's VIO camera pose) or none (the seed's PoseReg:
#   the root integrated from the first head pose)
/**/kinematic_node:
  ros__parameters:
    checkpoint: ""
    threads: 1
    anchor: vio
