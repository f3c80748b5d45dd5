"""The graph's contract: topic names, frame ids and encodings used by every node (no ROS import)."""
from __future__ import annotations

# --- topics ---------------------------------------------------------------------------------
# realsense2_camera 4.x, default camera_namespace/camera_name "camera"/"camera"
CAMERA_IMAGE = "/camera/camera/color/image_raw"
CAMERA_COMPRESSED = CAMERA_IMAGE + "/compressed"  # image_transport's compressed stream (transport_topic)
CAMERA_INFO = "/camera/camera/color/camera_info"
# align_depth.enable:=true: depth in the colour camera's pixels and intrinsics, 16UC1 millimetres, 0 = no return
CAMERA_DEPTH = "/camera/camera/aligned_depth_to_color/image_raw"
CAMERA_DEPTH_INFO = "/camera/camera/aligned_depth_to_color/camera_info"
# enable_accel:=true enable_gyro:=true unite_imu_method:=2 (linear interpolation): one sensor_msgs/Imu stream
CAMERA_IMU = "/camera/camera/imu"
LINE = "/croprow/line"  # the crop-row line; its message type is line_msg.LINE_TYPE (old bags: PolygonStamped)
OVERLAY = "/croprow/debug/overlay"  # sensor_msgs/Image rgb8
DIAGNOSTICS = "/diagnostics"  # diagnostic_msgs/DiagnosticArray
CMD_VEL = "/cmd_vel"  # geometry_msgs/TwistStamped (Clearpath Jazzy) or Twist by parameter
ODOM = "/odom"  # nav_msgs/Odometry from the simulator (Husky: /a200_XXXX/platform/odom)
CLOCK = "/clock"
MISSION = "/croprow/mission"  # croprow_interfaces/MissionState, latched: the controller's mission (mission_msg.py)
SIM_TRUTH = "/croprow/sim/ground_truth"  # geometry_msgs/Vector3Stamped: x = heading error (rad), y = lateral (m)
SIM_FIELD = "/croprow/sim/field"  # visualization_msgs/MarkerArray, latched: the plants in odom (top-down views)
SIM_READY = "/croprow/sim/ready"  # std_msgs/Header, lockstep hand-shake
# std_msgs/Bool, true = pressed; relative as Clearpath names it (/a200_XXXX/platform/emergency_stop): resolved
# in the controller's namespace, so a controller started with -r __ns:=/a200_0000 hears the robot's
ESTOP = "platform/emergency_stop"

# --- actions ---------------------------------------------------------------------------------
# croprow_interfaces/action/FollowRow, served by the controller; relative as Nav2 names its actions
# (navigate_to_pose): resolved in the controller's namespace (/follow_row, /a200_0000/follow_row)
FOLLOW_ROW = "follow_row"

# --- frames (REP-103/105) --------------------------------------------------------------------
CAMERA_OPTICAL_FRAME = "camera_color_optical_frame"
CAMERA_IMU_FRAME = "camera_imu_optical_frame"  # x right, y down, z forward (as the colour optical frame)
BASE_FRAME = "base_link"
ODOM_FRAME = "odom"

# --- encodings -------------------------------------------------------------------------------
SUPPORTED_IMAGE_ENCODINGS = ("rgb8", "bgr8", "mono8", "16UC1", "mono16")
COMPRESSED_FORMATS = ("jpeg", "png")

# node names (used by the launcher and for parameter files)
PERCEPTION_NODE = "croprow_perception"
CONTROLLER_NODE = "croprow_controller"
SIM_NODE = "croprow_sim"
LIFECYCLE_MANAGER_NODE = "croprow_lifecycle_manager"  # configures and activates perception, controller


def transport_topic(image_topic: str, compressed: bool) -> str:
    """image_transport's naming: the compressed stream of ``image_topic`` is ``<image_topic>/compressed``
    (a topic that already ends in /compressed is taken as it is)."""
    if compressed and not image_topic.rstrip("/").endswith("/compressed"):
        return image_topic.rstrip("/") + "/compressed"
    return image_topic
