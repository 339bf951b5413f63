# ros2 run ego_pose_ros physics_policy_node --ros-args --params-file config/physics_policy_node.yaml
# mode: policy (the residual policy on the kinematic pose) or zero_residual (PD tracking only)
# checkpoint: a policy checkpoint; empty for the shipped ego_pose_ros/checkpoints/policy_ours_rfc_vio_box_glutes_smooth.pt
# lambda_scale: k_lambda of /ego/pose/confidence's lambda_t (17.0, measured: dynamics/reward.py)
# adapt: online adaptation (a worker process fine-tunes the policy on the last adapt_window_s
#   seconds of frames, a new window every adapt_every_s; adapt_config: a fine-tuning YAML
#   for each round, empty for the worker's own: ego_pose_ros/dynamics/adaptation.py, ONLINE)
/**/physics_policy_node:
  ros__parameters:
    mode: policy
    checkpoint: ""
    lambda_scale: 17.0
    adapt: false
    adapt_window_s: 10.0
    adapt_every_s: 2.0
    adapt_config: ""
