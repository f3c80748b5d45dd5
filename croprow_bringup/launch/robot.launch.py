"""Perception and the controller on a robot, in its namespace, with a parameter file (ROS 2 from apt).

    ros2 launch croprow_bringup robot.launch.py                          # Husky A200 + D435i, a200_0000
    ros2 launch croprow_bringup robot.launch.py namespace:='' params_file:=/path/to/my_robot.yaml

The camera driver runs on its own (docs/user/robot.md). croprow's lifecycle_manager configures and
activates perception, then the controller. The controller starts disarmed unless the file sets
armed_on_start; arm it with ros2 service call /<namespace>/croprow_controller/enable.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

# perception and the controller wait unconfigured; croprow's lifecycle_manager configures and activates them
MANAGED = {"managed": True}


def generate_launch_description() -> LaunchDescription:
    namespace = LaunchConfiguration("namespace")
    params_file = LaunchConfiguration("params_file")
    return LaunchDescription([
        DeclareLaunchArgument("namespace", default_value="a200_0000",
                              description="the robot's namespace (Clearpath: a200_XXXX); '' for none"),
        DeclareLaunchArgument("params_file", description="ROS 2 parameter file of the robot",
                              default_value=PathJoinSubstitution([FindPackageShare("croprow_bringup"), "params",
                                                                  "husky_a200_d435i.yaml"])),
        Node(package="croprow_perception", executable="perception_node", namespace=namespace,
             parameters=[params_file, MANAGED], output="screen"),
        Node(package="croprow_control", executable="controller_node", namespace=namespace,
             parameters=[params_file, MANAGED], output="screen"),
        Node(package="croprow_bringup", executable="lifecycle_manager", namespace=namespace, output="screen",
             parameters=[params_file, {"node_names": ["croprow_perception", "croprow_controller"],
                                       "autostart": True}]),
    ])
