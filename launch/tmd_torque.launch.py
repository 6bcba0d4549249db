"""Launch the tmd_torque node suite with its configuration (for systems with `ros2 launch`).

    ros2 launch tmd_torque tmd_torque.launch.py

Where launch/launch_ros are not installed (the PyPI-wheel path), `ros2 run tmd_torque bringup`
(or `scripts/tmd bringup`) starts the same nodes with the same configuration files.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch_ros.actions import Node

from launch import LaunchDescription
from tmd_torque.ros.suite import SUITE


def generate_launch_description() -> LaunchDescription:
    config_dir = os.path.join(get_package_share_directory("tmd_torque"), "config")
    return LaunchDescription([
        Node(package="tmd_torque", executable=exe, name=exe, output="screen",
             parameters=[os.path.join(config_dir, config)])
        for exe, config in SUITE
    ])
