# ego_pose train-policy --data datasets/bench250 --out out/rfc_stale/policy.pt \
#     --config config/train_policy_rfc_vio_box_glutes_margin_smooth_stale.yaml \
#     --init-from ego_pose_ros/checkpoints/policy_ours_rfc_vio_box_glutes_smooth.pt
# The shipped default (the smooth run, config/train_policy_rfc_vio_box_glutes_margin_smooth.yaml)
# trained on with stalled kinematic targets in 30 % of the episodes (env.stale_target_fraction:
# over a window of 0.5-2.5 s each frame's target holds the window's first pose, placed on that
# frame's VIO camera; TakeReference.with_stale_targets). Why: on the sit takes of the test
# split the default's E_root is 18 % above the VIO-placed regressor's, and half of that gap is
# take_0216's sitting phase, where the regressor's pose stands while the person sits and the
# policy, trained only on the regressor's own training takes where it rarely fails, follows it
# half-way (root 12 cm high, pitched 11 deg back, the head camera at VIO's height). The reward
# still scores the truth, so a stalled window asks the policy to follow VIO and the chair.
# Everything else is the smooth run's.
# Measured (README, "The physics policy"; 2026-12-25, 45 min, 6.3 M samples): not kept. On the
# 41 sit, push and avoid test takes E_root sit 0.201 -> 0.205 (take_0216 0.567 -> 0.600), push
# 0.336 -> 0.333, avoid 0.185 -> 0.196; the fail-safe ended 7-15 episodes per iteration (1-3).
# A run continues with --resume (raise max_minutes first: it is the total).
# Field meanings: ego_pose_ros/dynamics/ppo.py, PPOConfig (env: dynamics/config.py, EnvConfig).
# Floats need a decimal point.
variant: ours_rfc
seed: 0
workers: 2
samples_per_iter: 16384
iterations: 3000
max_minutes: 45.0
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
  floor_margin: 0.002
  smooth_weight: 0.2
  smooth_scale: 0.0003
  stale_target_fraction: 0.3
  stale_target_s: [0.5, 2.5]
  kinematic_init_fraction: 0.5
  root_target: true
  vio_head: true
  max_root_error_m: 0.5
  root_orientation_scale: 200.0
  failsafe:
    max_tilt_deg: 20.0
    max_head_m: 0.7
checkpoint_every: 10
threads: 1
parallel_update: true
