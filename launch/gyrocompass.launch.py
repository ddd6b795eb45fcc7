"""Launch the ship-motion source and the simulated gyrocompass (colcon workspaces with ros2launch).

    ros2 launch gyrocompass_sim gyrocompass.launch.py

Both nodes read their parameters from the package's config/ (gyrocompass_node.yaml has every parameter
of the compass node with its default). The launch package is not installable from PyPI, so this file is
not exercised by the tests; in the venv start the two executables instead (README, "ROS 2 nodes").
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch_ros.actions import Node


def generate_launch_description():  # noqa: ANN201 - the launch API's entry point
    config = os.path.join(get_package_share_directory("gyrocompass_sim"), "config", "gyrocompass_node.yaml")
    return LaunchDescription(
        [
            Node(
                package="gyrocompass_sim",
                executable="ship_motion_node",
                name="ship_motion_node",
                parameters=[{"wait_for_subscribers": 1}],
            ),
            Node(
                package="gyrocompass_sim",
                executable="gyrocompass_node",
                name="gyrocompass_node",
                parameters=[config],
            ),
        ]
    )
