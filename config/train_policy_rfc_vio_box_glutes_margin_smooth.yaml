# ego_pose train-policy --data datasets/bench250 --out out/rfc_smooth/policy.pt \
#     --config config/train_policy_rfc_vio_box_glutes_margin_smooth.yaml \
#     --init-from out/rfc_margin/policy.pt
# The margin run (config/train_policy_rfc_vio_box_glutes_margin.yaml, 45 min from the shipped
# default on a 2 mm floor margin) trained on with a smoothness term (env.smooth_weight,
# r_acc: the simulated hinges' accelerations, dynamics/reward.py; weight 0.2 and K 0.0003, its
# 0.5 under the training's action noise, where a first start's K 0.0015 scored the noisy
# samples 0.03 on average and left the term without a gradient): its A_accel rose 17.9 ->
# 19.5 (push 19.1 -> 21.6, above PoseReg's 20.4) while its penetration fell 1.35 -> 0.87 mm,
# and the truth's joints accelerate about half as much as the policy's. Everything else is the
# margin run's.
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
