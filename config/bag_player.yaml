# ros2 run ego_pose_ros bag_player --ros-args --params-file config/bag_player.yaml
# Parameters: ego_pose_ros/nodes/bag_player.py. Doubles need a decimal point.
/**/bag_player:
  ros__parameters:
    bag: bags/samples/take_0000
    rate: 1.0
    loop: false
    start_offset: 0.0
    topics: ""
    publish_clock: true
    reliable_sensors: false
    wait_for_subscribers: ""
    wait_timeout_s: 30.0
    start_delay: 0.5
    verify: true
