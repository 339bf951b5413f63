# ros2 run ego_pose_ros recorder --ros-args --params-file config/recorder.yaml \
#     -p output:=out/my_recording        (a new folder; required)
/**/recorder:
  ros__parameters:
    output: ""
    topics: /ego/*,/diagnostics
    discovery_period_s: 0.5
