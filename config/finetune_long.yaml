# ego_pose evaluate ... --finetune-config config/finetune_long.yaml
# Fine-tuning with five times the policy step of config/finetune.yaml (Adam 1e-4, training's
# rate), twice the samples per iteration and no plateau rule: every run uses its 5 minutes
# (the issue's budget for a 6-second take on 2 cores). Measured (README, "The benchmark
# tables"): on three test takes it brings the best variant's head camera 24-42 % nearer
# VIO over the whole take and raises E_root on each (0.234 -> 0.283; 0.260 once r_a was scored
# on the action taken), so it is not the default.
# Field meanings: ego_pose_ros/dynamics/finetune.py, FinetuneConfig (ppo: dynamics/ppo.py).
# Floats need a decimal point.
terms: [r_hp, r_hq, r_hv, r_p_kin, r_a]
adaptive_lambda: true
w_hp: 0.3
w_hq: 0.2
w_hv: 0.1
w_p: 0.2
w_a: 0.2
max_head_error_m: 0.5
accept: true
lambda_scale: 17.0
ppo:
  seed: 0
  workers: 2
  envs_per_worker: 8
  samples_per_iter: 4096
  iterations: 400
  max_minutes: 5.0
  plateau_iters: 1000
  plateau_tol: 0.002
  epochs: 5
  minibatch: 1024
  policy_lr: 0.0001
  value_lr: 0.0003
  value_warmup_iters: 2
  checkpoint_every: 20
  threads: 2
  env:
    horizon: 60
