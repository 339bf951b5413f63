"""The humanoid body: MJCF built from the CMU skeleton, its joint layout and kinematics."""
