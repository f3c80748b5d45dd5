# A generic differential-drive robot: commands on /cmd_vel, odometry on /odom, a RealSense colour camera
# with realsense2_camera's default names. Copy this file, change what differs, and pass it:
#   ros2 launch croprow_bringup robot.launch.py namespace:='' params_file:=/path/to/my_robot.yaml
#   croprow launch robot --params /path/to/my_robot.yaml
# Every name is in docs/user/parameters.md.
/**/croprow_perception:
  ros__parameters:
    image_topic: /camera/camera/color/image_raw
    compressed: false                   # true: subscribe <image_topic>/compressed (JPEG)
    camera_info_topic: /camera/camera/color/camera_info
    odom_topic: /odom
    camera:
      height_m: 0.9       # m above the ground
      pitch_deg: -25.0  # negative: looking down
      forward_m: 0.35     # m ahead of base_link

/**/croprow_controller:
  ros__parameters:
    cmd_vel_topic: /cmd_vel
    stamped: true          # geometry_msgs/TwistStamped (Jazzy's convention); false: Twist
    odom_topic: /odom
    estop_topic: ""        # no e-stop topic; a std_msgs/Bool topic here disarms while it is true
    armed_on_start: false
    linear_speed_mps: 0.4      # m/s
    max_linear_mps: 1.0        # m/s
    max_angular_radps: 1.0       # rad/s

# configures and activates perception, then the controller; Ctrl-C on it deactivates them (the controller's
# zero). node_names and autostart: the launch files set them to the nodes they start
/**/croprow_lifecycle_manager:
  ros__parameters:
    transition_timeout_s: 60.0   # s for each transition's answer (perception's configure loads the network)
    service_timeout_s: 60.0      # s for a node's lifecycle services to appear after its start
