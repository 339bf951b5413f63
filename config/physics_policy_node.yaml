# ros2 run ego_pose_ros physics_policy_node --ros-args --params-file config/physics_policy_node.yaml
# mode: zero_residual (PD tracking of the kinematic pose) until a policy checkpoint exists
physics_policy_node:
  ros__parameters:
    mode: zero_residual
