# ego_pose train-policy --config config/train_policy_rfc_vio_box_head07.yaml \
#     --init-from ego_pose_ros/checkpoints/policy_ours_rfc_vio_box.pt
# The box policy's run (config/train_policy_rfc_vio_box.yaml: ours_rfc with VIO in its
# state, the stiff floor, a box that slides) with the fail-safe's head test at 0.7 m instead
# of 0.5. At test time alone, 0.7 m cut the box policy's resets from 0.54 to 0.17 per
# take on the 41 interaction takes of the test split and let the sit the regressor misses
# (take_0216) succeed, at a higher sit E_root (0.198 -> 0.219): README, "The physics
# policy". This run asks whether a policy trained under that rule keeps the resets down
# without the root error. Measured: 35 minutes (the shipped default since 2026-12-24) cut the
# resets from 0.54 to 0.17 per take on those 41 takes, sit E_root 0.198 -> 0.205; 40 minutes
# more (--resume at max_minutes 75) gave 0.24 and 0.214 and was not kept (the card).
# A run continues with --resume (raise max_minutes first: it is the
# total).
# Field meanings: ego_pose_ros/dynamics/ppo.py, PPOConfig (env: dynamics/config.py, EnvConfig).
# Floats need a decimal point.
variant: ours_rfc
seed: 0
workers: 2
samples_per_iter: 16384
iterations: 3000
max_minutes: 35.0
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
  physics_hz: 210.0
  substeps: 7
  contact_timeconst: 0.0096
  box_friction: 0.25
  kinematic_init_fraction: 0.5
  root_target: true
  vio_head: true
  max_root_error_m: 0.5
  failsafe:
    max_tilt_deg: 20.0
    max_head_m: 0.7
checkpoint_every: 10
threads: 1
parallel_update: true
