# ego_pose train-policy --config config/train_policy_ours_today.yaml
# The seed-faithful ours (its action: a residual on the kinematic pose's hinges, no root
# forces; its state: no VIO) retrained on today's body and loop: x2 gains, every kinematic
# target placed on VIO, the stiff floor and the sliding box of the shipped default, the
# fail-safe (tilt 20 deg, head 0.7 m) in training as at test, and the PPO settings of the
# ours_rfc runs (16,384 samples an iteration, minibatches of 4,096, Adam 1e-4). It starts
# from a zero residual (plain PD tracking of the placed kinematic pose), not from
# policy_ours.pt, whose residual was learnt for the x0.5 body and a dead-reckoned target
# (on today's loop it has a higher E_root than a zero residual: policy_ours.md).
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
