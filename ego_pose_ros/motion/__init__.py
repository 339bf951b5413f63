"""Motion from mocap (layer 2): validation, retargeting of the CMU skeletons onto the humanoid,
what it measures of the result; the Motion type. The BVH reader is ego_pose_ros/bvh.py."""
