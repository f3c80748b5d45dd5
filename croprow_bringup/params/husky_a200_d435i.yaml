# Clearpath Husky A200 (Clearpath's ROS 2 Jazzy stack, namespace a200_0000) with an Intel RealSense D435i
# started by realsense2_camera 4.x with its default names, looking forward and down at -25 degrees.
#   ros2 launch croprow_bringup robot.launch.py                       # this file, namespace a200_0000
#   croprow launch robot --params croprow_bringup/params/husky_a200_d435i.yaml
# "/**/NODE" matches the node in any namespace (ros2 launch starts them in a200_0000, croprow launch in /).
# Another robot number: replace a200_0000 here and pass namespace:=a200_XXXX. Every name is in
# docs/user/parameters.md; tests/test_launch_files.py checks each name and value against the nodes.
/**/croprow_perception:
  ros__parameters:
    # the driver's JPEG stream (image_transport's compressed plugin): a raw 1280x720 frame does not fit
    # stock FastDDS's shared-memory segment (docs/user/robot.md, "Raw frames or JPEG")
    image_topic: /camera/camera/color/image_raw
    compressed: true
    camera_info_topic: /camera/camera/color/camera_info
    odom_topic: /a200_0000/platform/odom/filtered   # the EKF's wheels + IMU; .../platform/odom: wheels only
    camera:
      height_m: 0.9       # m above the ground: measure your mount (docs/user/calibration.md)
      pitch_deg: -25.0
      forward_m: 0.35     # m ahead of base_link

/**/croprow_controller:
  ros__parameters:
    cmd_vel_topic: /a200_0000/cmd_vel   # Clearpath's twist_mux input, geometry_msgs/TwistStamped
    stamped: true
    odom_topic: /a200_0000/platform/odom/filtered
    estop_topic: /a200_0000/platform/emergency_stop   # absolute: the same under croprow launch (nodes in /)
    armed_on_start: false                  # arm with ~/enable (docs/user/robot.md, "Arm")
    min_publish_rate_hz: 10.0                 # twist_mux drops an external command after 0.5 s
    max_linear_mps: 1.0                        # the A200's top speed, m/s
    linear_speed_mps: 0.4

# configures and activates perception, then the controller; Ctrl-C on it deactivates them (the controller's
# zero). node_names and autostart: the launch files set them to the nodes they start
/**/croprow_lifecycle_manager:
  ros__parameters:
    transition_timeout_s: 60.0   # s for each transition's answer (perception's configure loads the network)
    service_timeout_s: 60.0      # s for a node's lifecycle services to appear after its start
