"""ament_python package ego_pose_ros (works with colcon build and with a plain pip install)."""

from glob import glob

from setuptools import find_packages, setup

package_name = "ego_pose_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={
        package_name: ["data/cmu/*.bvh", "data/cmu/*.md", "data/cmu/*.csv",
                       "data/cmu_turns/*.bvh", "data/cmu_turns/*.md",
                       "checkpoints/*.pt", "checkpoints/*.md", "checkpoints/*.png",
                       "checkpoints/*.json"],
        f"{package_name}.humanoid": ["assets/*.xml"],
    },
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/config", glob("config/*.yaml")),
        (f"share/{package_name}/launch", glob("launch/*.launch.py")),
        # Executables where `ros2 run ego_pose_ros <name>` looks. colcon puts the console
        # scripts there (setup.cfg); pip ignores setup.cfg's script dirs, so these small
        # wrappers are installed as data, which pip keeps executable.
        (f"lib/{package_name}", glob("scripts/*")),
        # the sample recordings, for `ego_pose run` without --bag after an install
        (f"share/{package_name}/bags/samples", glob("bags/samples/*.json")),
    ] + [(f"share/{package_name}/{d}", glob(f"{d}/*")) for d in sorted(glob("bags/samples/take_*"))],
    python_requires=">=3.10",
    install_requires=[
        "numpy>=1.26",
        "scipy>=1.11",
        "mujoco>=3.2",
        "torch==2.13.0",
        "opencv-python-headless>=4.8",
        "rosbags>=0.10",
        "mcap>=1.1",
        "mcap-ros2-support>=0.5",
        "imageio>=2.31",
        "imageio-ffmpeg>=0.5",
        "pyyaml>=6.0",
        "tqdm>=4.66",
        "matplotlib>=3.8",
        "gymnasium>=1.0",
        "threadpoolctl>=3.1",
        "foxglove-sdk>=0.30",
    ],
    zip_safe=False,
    maintainer="ego_pose_ros developers",
    maintainer_email="dev@ego-pose-ros.invalid",
    description="Online egocentric 3D full-body pose and object interaction with a "
                "MuJoCo-simulated humanoid, as ROS 2 nodes.",
    license="MIT",
    extras_require={"test": ["pytest>=8", "websockets>=12"], "ray": ["ray>=2.40"]},
    entry_points={
        "console_scripts": [
            "ego_pose = ego_pose_ros.cli:main",
            "bag_player = ego_pose_ros.nodes.bag_player:main",
            "camera_vio_node = ego_pose_ros.nodes.camera_vio:main",
            "kinematic_node = ego_pose_ros.nodes.kinematic:main",
            "object_pose_node = ego_pose_ros.nodes.object_pose:main",
            "recorder = ego_pose_ros.nodes.recorder:main",
            "physics_policy_node = ego_pose_ros.nodes.physics_policy:main",
        ],
    },
)
