"""The MuJoCo field simulator with perception and the controller on its clock (ROS 2 from apt).

    ros2 launch croprow_bringup sim.launch.py
    ros2 launch croprow_bringup sim.launch.py scenario:=field     # a name in croprow_sim/scenarios or a file

The same graph as 'croprow launch sim'; the controller starts armed (params/sim.yaml).
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

# perception and the controller wait unconfigured; croprow's lifecycle_manager configures and activates them
MANAGED = {"managed": True}


def generate_launch_description() -> LaunchDescription:
    params_file = LaunchConfiguration("params_file")
    return LaunchDescription([
        DeclareLaunchArgument("params_file", description="ROS 2 parameter file of the three nodes",
                              default_value=PathJoinSubstitution([FindPackageShare("croprow_bringup"), "params",
                                                                  "sim.yaml"])),
        DeclareLaunchArgument("scenario", default_value="",
                              description="scenario name in croprow_sim/scenarios or YAML file; '' = default"),
        Node(package="croprow_sim", executable="sim_node", output="screen", parameters=[
            params_file, {"scenario": ParameterValue(LaunchConfiguration("scenario"), value_type=str)}]),
        Node(package="croprow_perception", executable="perception_node", parameters=[params_file, MANAGED],
             output="screen"),
        Node(package="croprow_control", executable="controller_node", parameters=[params_file, MANAGED],
             output="screen"),
        Node(package="croprow_bringup", executable="lifecycle_manager", output="screen",
             parameters=[params_file, {"node_names": ["croprow_perception", "croprow_controller"],
                                       "autostart": True}]),
    ])
