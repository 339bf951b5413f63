# ego_pose train-kinematic --config config/train_kinematic.yaml
# Field meanings: ego_pose_ros/kinematic/train.py, TrainConfig. Floats need a decimal point.
seed: 0
window: 90
batch: 16
lr: 0.001
lr_final: 0.00005
max_steps: 20000
max_minutes: 40.0
grad_clip: 1.0
eval_every: 250
checkpoint_every: 500
threads: 2
