# ego_pose train-kinematic --config config/train_kinematic_cross_subject.yaml
# The cross-subject regressor: train_kinematic.yaml on the cross_subject_split train set (the
# held-out subjects 02, 05, 06 never seen), with a 30-minute budget.
# Field meanings: ego_pose_ros/kinematic/train.py, TrainConfig. Floats need a decimal point.
seed: 0
window: 90
batch: 16
lr: 0.001
lr_final: 0.00005
max_steps: 20000
max_minutes: 30.0
grad_clip: 1.0
eval_every: 250
checkpoint_every: 500
threads: 2
split_key: cross_subject_split
