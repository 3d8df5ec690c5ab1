"""Start the ismpc_ros node graph for HRP4 on the robot PC (params/hrp4.yaml).

    ros2 launch ismpc_ros hrp4.launch.py [sta_enabled:=true|false] [use_sim_time:=true|false]
        [with_plant:=true|false]

with_plant starts the embedded LIP plant too (the closed loop without a robot).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

ROBOT = "hrp4"


def generate_launch_description():
    """The four nodes of the graph with the robot's params file."""
    params = os.path.join(get_package_share_directory("ismpc_ros"), "params", f"{ROBOT}.yaml")
    use_sim_time = LaunchConfiguration("use_sim_time")
    common = [params, {"use_sim_time": use_sim_time}]
    return LaunchDescription([
        DeclareLaunchArgument("sta_enabled", default_value="true"),
        DeclareLaunchArgument("use_sim_time", default_value="true"),
        DeclareLaunchArgument("with_plant", default_value="true"),
        Node(package="ismpc_ros", executable="footstep_plan_node", parameters=common),
        Node(package="ismpc_ros", executable="sta_node",
             parameters=common + [{"sta_enabled": LaunchConfiguration("sta_enabled")}]),
        Node(package="ismpc_ros", executable="gait_generator_node", parameters=common),
        Node(package="ismpc_ros", executable="lip_plant_node", parameters=common,
             condition=IfCondition(LaunchConfiguration("with_plant"))),
    ])
