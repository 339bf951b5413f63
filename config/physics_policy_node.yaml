# ros2 run ego_pose_ros physics_policy_node --ros-args --params-file config/physics_policy_node.yaml
# mode: policy (the residual policy on the kinematic pose) or zero_residual (PD tracking only)
# checkpoint: a policy checkpoint; empty for the shipped ego_pose_ros/checkpoints/policy_ours_rfc_vio.pt
/**/physics_policy_node:
  ros__parameters:
    mode: policy
    checkpoint: ""
