# ego_pose train-policy --config config/train_policy_imitation_vio_box.yaml \
#     --init-from out/imitation_stiff.pt
# The imitation run (true targets, VIO in the state) on the stiff floor with a box that
# slides (sliding friction 0.25, as config/train_policy_rfc_vio_box.yaml), so that the
# benchmark's ground_truth_policy row runs on the shipped policy's physics. Started from the
# shipped policy_ours_rfc_vio_imitation.pt continued for 35 minutes with
# config/train_policy_imitation_vio_stiff.yaml (--out out/imitation_stiff.pt, stopped then;
# the card gives each segment). A run continues with --resume (raise max_minutes first: it is
# the total).
# Field meanings: ego_pose_ros/dynamics/ppo.py, PPOConfig (env: dynamics/config.py, EnvConfig).
# Floats need a decimal point.
variant: ours_rfc
targets: truth
seed: 0
workers: 2
samples_per_iter: 16384
iterations: 3000
max_minutes: 80.0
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
  kinematic_init_fraction: 0.0
  root_target: true
  vio_head: true
  max_root_error_m: 0.5
  failsafe:
    max_tilt_deg: 20.0
    max_head_m: 0.5
checkpoint_every: 10
threads: 1
parallel_update: true
