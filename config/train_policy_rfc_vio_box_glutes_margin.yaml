# ego_pose train-policy --data datasets/bench250 --out out/rfc_margin/policy.pt \
#     --config config/train_policy_rfc_vio_box_glutes_margin.yaml \
#     --init-from ego_pose_ros/checkpoints/policy_ours_rfc_vio_box_glutes.pt
# The shipped default (config/train_policy_rfc_vio_box_glutes.yaml) trained on with a 2 mm
# floor margin (env.floor_margin, 2026-12-25): MuJoCo's soft contact pushes a sole only once
# it has sunk into the floor, so the default's loaded soles sat 1.6 mm below it on average on
# the avoid takes of the test split (the VIO-placed regressor's poses 1.15). Run untrained on
# the margin, the default read 0.98 mm there at 2 mm (1.26 at 1 mm, 0.79 at 3 mm) with its
# E_root and A_accel unchanged (docs/PERFORMANCE.md). Everything else is the default's run.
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
