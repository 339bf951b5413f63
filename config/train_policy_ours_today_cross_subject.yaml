# ego_pose train-policy --config config/train_policy_ours_today_cross_subject.yaml \
#     --kinematic ego_pose_ros/checkpoints/kinematic_posereg_cross_subject.pt
# The cross-subject seed-faithful ours: config/train_policy_ours_today.yaml (the seed's action
# and state from a zero residual on today's body and loop) on the cross_subject_split train
# set, with the cross-subject regressor's targets placed on VIO. It replaces
# policy_ours_cross_subject.pt, trained on the x0.5 body and a dead-reckoned target.
# A run continues with --resume (raise max_minutes first: it is the total).
variant: ours
seed: 0
workers: 2
samples_per_iter: 16384
iterations: 3000
max_minutes: 55.0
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
  physics_hz: 210.0
  substeps: 7
  contact_timeconst: 0.0096
  box_friction: 0.25
  failsafe:
    max_tilt_deg: 20.0
    max_head_m: 0.7
checkpoint_every: 10
threads: 1
parallel_update: true
split_key: cross_subject_split
