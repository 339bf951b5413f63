"""ego_pose_ros: egocentric 3D body pose with a MuJoCo-simulated humanoid, as ROS 2 nodes."""
