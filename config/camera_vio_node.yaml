# ros2 run ego_pose_ros camera_vio_node --ros-args --params-file config/camera_vio_node.yaml
/**/camera_vio_node:
  ros__parameters:
    flow_cell: 4
    max_vio_gap_s: 0.1
    vio_wait_s: 0.5
    reliable_input: false
    threads: 1
    # the camera's optical frame in the frame VIO reports: x y z (m), qw qx qy qz
    camera_from_vio: [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    # an image stamped more than this after the latest VIO (or VIO this far after the
    # previous VIO) is skipped as mis-stamped (s)
    max_stamp_lead_s: 10.0
