<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ego_pose_ros</name>
  <version>0.1.0</version>
  <description>
    Online estimation of the 3D full-body pose of a person wearing a head-mounted camera,
    and of their interaction with objects, made physically valid by a humanoid simulated
    in MuJoCo: kinematic regression from egocentric video, an object-aware residual PPO
    policy, and test-time fine-tuning against the camera's VIO trajectory.
  </description>
  <maintainer email="dev@ego-pose-ros.invalid">ego_pose_ros developers</maintainer>
  <license>MIT</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-imageio</exec_depend>
  <!-- From PyPI, with no rosdep key: mujoco, torch==2.13.0, rosbags, mcap,
       mcap-ros2-support, imageio-ffmpeg (setup.py's install_requires; `make run` installs
       them). From Debian, for MuJoCo's off-screen EGL rendering: libegl1, libgl1,
       libegl-mesa0. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
