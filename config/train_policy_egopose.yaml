# ego_pose train-policy --config config/train_policy_egopose.yaml  (the EgoPose baseline, with
# the PPO settings of the ours_rfc runs: 16,384 samples per iteration from two rollout workers)
# Field meanings: ego_pose_ros/dynamics/ppo.py, PPOConfig (env: dynamics/config.py, EnvConfig).
# Floats need a decimal point.
variant: egopose
seed: 0
workers: 2
samples_per_iter: 16384
iterations: 2000
max_minutes: 100.0
epochs: 5
minibatch: 4096
gamma: 0.95
lam: 0.95
clip: 0.2
policy_lr: 0.0001
value_lr: 0.0003
max_grad_norm: 1.0
log_std: -2.3
hidden: [300, 200]
obs_clip: 5.0
value_warmup_iters: 3
env:
  horizon: 90
  kinematic_init_fraction: 0.5
  root_target: true
  max_root_error_m: 0.5
  failsafe:
    max_tilt_deg: 20.0
    max_head_m: 0.5
checkpoint_every: 10
threads: 1
parallel_update: true
