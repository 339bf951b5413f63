# ego_pose train-policy --config config/train_policy_rfc_vio_sharp.yaml \
#     --init-from ego_pose_ros/checkpoints/policy_ours_rfc_vio.pt
# The shipped ours_rfc_vio policy trained on with a sharper root position term: r_rp's K 200
# instead of 45 (env.root_position_scale). At the shipped policy's 7 cm root position error
# K 45 scores 0.80 and 3 cm 0.96, so the reward hardly asks for the VIO-placed pose's 3 cm;
# K 200 scores them 0.37 and 0.84. Everything else is config/train_policy_rfc_vio.yaml's.
# Measured (README, "Where the shipped policy's root error comes from"): 60 minutes from the
# shipped policy left overall E_root where it was (0.260 against 0.261) and doubled the resets.
# A run continues with --resume (raise max_minutes first: it is the total).
# Field meanings: ego_pose_ros/dynamics/ppo.py, PPOConfig (env: dynamics/config.py, EnvConfig).
# Floats need a decimal point.
variant: ours_rfc
seed: 0
workers: 2
samples_per_iter: 16384
iterations: 3000
max_minutes: 60.0
epochs: 5
minibatch: 4096
gamma: 0.95
lam: 0.95
clip: 0.2
policy_lr: 0.0001
value_lr: 0.0003
max_grad_norm: 1.0
log_std: -2.3
wrench_log_std: -0.7
hidden: [300, 200]
obs_clip: 5.0
value_warmup_iters: 3
env:
  horizon: 90
  kinematic_init_fraction: 0.5
  root_target: true
  vio_head: true
  max_root_error_m: 0.5
  root_position_scale: 200.0
  failsafe:
    max_tilt_deg: 20.0
    max_head_m: 0.5
checkpoint_every: 10
threads: 1
parallel_update: true
