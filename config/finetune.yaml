# ego_pose finetune --bag BAG --out CKPT --config config/finetune.yaml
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
  samples_per_iter: 2048
  iterations: 400
  max_minutes: 3.0
  plateau_iters: 10
  plateau_tol: 0.002
  epochs: 5
  minibatch: 512
  policy_lr: 0.00002
  value_lr: 0.0003
  value_warmup_iters: 2
  checkpoint_every: 20
  threads: 2
  env:
    horizon: 60
