# ego_pose train-policy --data datasets/bench250 --out out/rfc_smooth_cross/policy.pt \
#     --config config/train_policy_rfc_vio_box_glutes_margin_smooth_cross_subject.yaml \
#     --kinematic ego_pose_ros/checkpoints/kinematic_posereg_cross_subject.pt \
#     --init-from ego_pose_ros/checkpoints/policy_ours_rfc_vio_box_glutes_cross_subject.pt
# The cross-subject counterpart of the shipped default's last two segments
# (config/train_policy_rfc_vio_box_glutes_margin.yaml, then
# config/train_policy_rfc_vio_box_glutes_margin_smooth.yaml) in one: the cross-subject glutes
# policy (the cross_subject_split train set, the held-out subjects never seen) trained on with
# the 2 mm floor margin and the smoothness term at once, for the same 45 minutes as one of them.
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
split_key: cross_subject_split
