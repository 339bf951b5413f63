# Retargeting of BVH mocap onto the humanoid (ego_pose inspect-motion --config, and the data
# set generator). Field meanings: ego_pose_ros/motion/retarget.py, RetargetConfig.
# Write floats with a decimal point.
fps: 30.0
ground_percentile: 2.0
level_floor: true
floor_tilt_report: 0.005
uneven_floor_m: 0.05
max_root_speed_m_s: 10.0
max_joint_speed_deg_s: 1500.0
