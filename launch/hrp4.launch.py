"""The ismpc_ros node graph for HRP4: graph.launch.py with robot:=hrp4.

ros2 launch ismpc_ros hrp4.launch.py [sta_enabled:=...] [use_sim_time:=...]
[with_plant:=...]
"""

from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import PathJoinSubstitution
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription


def generate_launch_description():
    """Include the graph with this robot's params."""
    graph = PathJoinSubstitution([FindPackageShare("ismpc_ros"), "launch", "graph.launch.py"])
    return LaunchDescription([
        IncludeLaunchDescription(PythonLaunchDescriptionSource(graph),
                                 launch_arguments={"robot": "hrp4"}.items()),
    ])
