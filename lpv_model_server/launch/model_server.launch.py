"""Launch the model server with the packaged parameter file (grid_file can be overridden)."""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    params = Path(get_package_share_directory("lpv_model_server")) / "config" / "model_server.yaml"
    return LaunchDescription([
        DeclareLaunchArgument("grid_file", description="grid file written by lpv-grid build"),
        Node(package="lpv_model_server", executable="model_server", name="lpv_model_server",
             parameters=[str(params), {"grid_file": LaunchConfiguration("grid_file")}], output="screen"),
    ])
