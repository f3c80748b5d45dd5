"""A recorded bag through perception (and the controller, disarmed) on the bag's clock (ROS 2 from apt).

    ros2 launch croprow_bringup replay.launch.py bag:=/path/to/bag
    ros2 launch croprow_bringup replay.launch.py bag:=/path/to/bag \\
        image_topic:=/camera/camera/color/image_raw/compressed compressed:=true odom_topic:=/a200_0000/platform/odom

The bag's image (with its camera_info, IMU, TF and odometry) is played with /clock; its own lines and
cmd_vel are not, so they do not mix with the live nodes'. 'croprow launch replay BAG' chooses the
image topic from the bag by itself.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

# perception and the controller wait unconfigured; croprow's lifecycle_manager configures and activates them
MANAGED = {"managed": True}


def generate_launch_description() -> LaunchDescription:
    params_file = LaunchConfiguration("params_file")
    image_topic = LaunchConfiguration("image_topic")
    on_bag_time = {"use_sim_time": True, "odom_topic": LaunchConfiguration("odom_topic")}
    return LaunchDescription([
        DeclareLaunchArgument("bag", description="rosbag2 folder or file"),
        DeclareLaunchArgument("image_topic", default_value="/camera/camera/color/image_raw",
                              description="the bag's colour image topic (raw or .../compressed)"),
        DeclareLaunchArgument("compressed", default_value="false",
                              description="true when image_topic carries sensor_msgs/CompressedImage"),
        DeclareLaunchArgument("odom_topic", default_value="/odom", description="the bag's odometry topic"),
        DeclareLaunchArgument("params_file", description="ROS 2 parameter file of perception and the controller",
                              default_value=PathJoinSubstitution([FindPackageShare("croprow_bringup"), "params",
                                                                  "generic.yaml"])),
        # waits up to 60 s for perception to subscribe (it loads its model first); the graph ends with the bag
        Node(package="croprow_bringup", executable="replay_node", output="screen", on_exit=Shutdown(),
             arguments=[LaunchConfiguration("bag"), "--clock", "--image-topic", image_topic,
                        "--start-delay", "60", "--wait-for", image_topic]),
        Node(package="croprow_perception", executable="perception_node", output="screen",
             parameters=[params_file, on_bag_time, MANAGED,
                         {"image_topic": ParameterValue(image_topic, value_type=str),
                          "compressed": LaunchConfiguration("compressed")}]),
        Node(package="croprow_control", executable="controller_node", output="screen",
             parameters=[params_file, on_bag_time, MANAGED, {"armed_on_start": False}]),
        Node(package="croprow_bringup", executable="lifecycle_manager", output="screen",
             parameters=[params_file, {"node_names": ["croprow_perception", "croprow_controller"],
                                       "autostart": True}]),
    ])
