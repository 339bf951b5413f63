"""Kinematic pose regression (PoseReg): optical flow, the regressor, training, inference."""
