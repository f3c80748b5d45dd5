"""Simulator node: renders the D435i view, publishes camera, odometry, /clock and ground truth,
and drives the robot from cmd_vel. Optional lockstep makes results independent of CPU speed."""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import ClassVar

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Twist, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, Imu
from visualization_msgs.msg import Marker, MarkerArray

from croprow_msgs_py import names, qos
from croprow_msgs_py.config import setting
from croprow_msgs_py.image_conv import numpy_to_image, rgb_to_compressed
from croprow_msgs_py.line_msg import LineMessageError, decode_line, line_message_type
from croprow_msgs_py.node_main import StartupError, run_node
from croprow_msgs_py.params import ParameterHandler
from croprow_msgs_py.stamps import to_time

from .scenario import ScenarioError, load_scenario
from .simulation import Simulation


@dataclass(frozen=True)
class SimSettings:
    """Parameters of the simulator node (the field, camera and robot come from the scenario)."""

    # earlier names of fields: a value given by one is refused, naming the field's name now
    RENAMED: ClassVar[dict[str, str]] = {"lockstep_timeout": "lockstep_timeout_s", "start_x": "start_x_m",
                                         "start_lateral": "start_lateral_m", "depth_rate": "depth_rate_hz",
                                         "imu_rate": "imu_rate_hz"}
    scenario: str = setting("", "scenario YAML file or name in croprow_sim/scenarios (empty = default)", live=False)
    scenario_set: str = setting("", "overrides 'section.key=value;…' applied to the scenario", live=False)
    lockstep: bool = setting(True, "publish the next frame only after perception and controller answered")
    lockstep_timeout_s: float = setting(0.4, "wall seconds to wait for an answer before going on", 0.01, 60.0)
    camera: bool = setting(True, "publish camera frames; false: a camera outage (odometry and /clock go on, in "
                                 "real time: no frame to wait for)")
    start_x_m: float = setting(0.0, "start position along the row (m)", live=False)
    start_lateral_m: float = setting(0.0, "start offset from the row, left positive (m)", live=False)
    start_heading_deg: float = setting(0.0, "start heading relative to the row, left positive (deg)", live=False)
    cmd_vel_stamped: bool = setting(True, "cmd_vel is geometry_msgs/TwistStamped (false: Twist)", live=False)
    stop_at_row_end: bool = setting(True, "servoing trials: pause when the robot has driven row_length of rows "
                                          "that run on (row_extension > 0); fields whose rows end run on")
    loop_row: bool = setting(False, "at row_length of rows that run on, move the robot back to the row's start "
                                    "(its offset and heading to the row kept; odometry and clock go on): an "
                                    "endless row (croprow bench soak); before stop_at_row_end")
    publish_compressed: bool = setting(False, "also publish JPEG CompressedImage on .../image_raw/compressed",
                                       live=False)
    depth_rate_hz: float = setting(0.0, "aligned depth images per simulated second (0 = none; each costs a render "
                                     "as long as a colour frame's)", 0.0, 30.0, live=False)
    imu_rate_hz: float = setting(0.0, "IMU samples per simulated second on camera/camera/imu (0 = none)", 0.0, 400.0,
                              live=False)

    def __post_init__(self) -> None:
        if not 0.01 <= self.lockstep_timeout_s <= 60:
            raise ValueError(f"lockstep_timeout_s must be within 0.01..60 s, got {self.lockstep_timeout_s}")
        if not (0 <= self.depth_rate_hz <= 30 and 0 <= self.imu_rate_hz <= 400):
            raise ValueError("depth_rate_hz within 0..30 Hz and imu_rate_hz within 0..400 Hz (0 = off)")


def imu_message(accel, gyro, stamp: Time, accel_sd: float, gyro_sd: float) -> Imu:
    """A sample as realsense2_camera's united IMU stream sends it: no orientation (covariance[0] = −1)."""
    msg = Imu()
    msg.header.stamp = stamp
    msg.header.frame_id = names.CAMERA_IMU_FRAME
    msg.orientation_covariance[0] = -1.0
    msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = (float(v) for v in accel)
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = (float(v) for v in gyro)
    for i in (0, 4, 8):
        msg.linear_acceleration_covariance[i] = accel_sd ** 2
        msg.angular_velocity_covariance[i] = gyro_sd ** 2
    return msg


def camera_info(cam, stamp: Time) -> CameraInfo:
    info = CameraInfo()
    info.header.stamp = stamp
    info.header.frame_id = names.CAMERA_OPTICAL_FRAME
    info.width, info.height = cam.width, cam.height
    info.distortion_model = "plumb_bob"
    info.d = [0.0] * 5
    K = cam.K
    info.k = [float(v) for v in K.ravel()]
    info.r = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
    info.p = [K[0, 0], 0.0, K[0, 2], 0.0, 0.0, K[1, 1], K[1, 2], 0.0, 0.0, 0.0, 1.0, 0.0]
    return info


def field_markers(sim: Simulation, stamp) -> MarkerArray:
    """Crops (green) and weeds (brown) as two SPHERE_LIST markers in odom (the sim's odom starts at
    the robot's start position, axes as the field's)."""
    out = MarkerArray()
    x0, y0 = sim.start[0], sim.start[1]
    for i, (ns, weed, rgb) in enumerate((("crops", False, (0.2, 0.8, 0.2)), ("weeds", True, (0.6, 0.4, 0.1)))):
        m = Marker()
        m.header.stamp = stamp
        m.header.frame_id = names.ODOM_FRAME
        m.ns, m.id, m.type, m.action = ns, i, Marker.SPHERE_LIST, Marker.ADD
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = 0.08
        m.color.r, m.color.g, m.color.b, m.color.a = (*rgb, 1.0)
        m.points = [Point(x=pl.x - x0, y=pl.y - y0, z=0.0) for pl in sim.field.plants if pl.weed == weed]
        out.markers.append(m)
    return out


class SimNode(Node):
    """Runs a Simulation in its own thread; embeddable (experiment runner) or standalone."""

    def __init__(self, overrides: dict | None = None, autostart: bool = True, context=None) -> None:
        super().__init__(names.SIM_NODE, context=context, parameter_overrides=[
            Parameter(k, value=v) for k, v in (overrides or {}).items()])
        self.settings = ParameterHandler(self, {"node": (SimSettings, "")})
        p: SimSettings = self.settings["node"]
        try:
            sets = [x.strip() for x in p.scenario_set.split(";") if x.strip()]
            self.scenario = load_scenario(p.scenario or None, sets)
        except ScenarioError as exc:
            raise StartupError(str(exc)) from None
        self.sim = Simulation(self.scenario)
        self.sim.reset(p.start_x_m, p.start_lateral_m, p.start_heading_deg)
        self.period = 1.0 / self.scenario.camera.rate
        self.image_pub = self.create_publisher(Image, names.CAMERA_IMAGE, qos.CAMERA_PUB)
        self.info_pub = self.create_publisher(CameraInfo, names.CAMERA_INFO, qos.CAMERA_PUB)
        self.compressed_pub = self.create_publisher(CompressedImage, names.CAMERA_COMPRESSED, qos.CAMERA_PUB) \
            if p.publish_compressed else None
        self.depth_pub = self.create_publisher(Image, names.CAMERA_DEPTH, qos.CAMERA_PUB) if p.depth_rate_hz else None
        self.depth_info_pub = self.create_publisher(CameraInfo, names.CAMERA_DEPTH_INFO, qos.CAMERA_PUB) \
            if p.depth_rate_hz else None
        self.imu_pub = self.create_publisher(Imu, names.CAMERA_IMU, qos.RESULT) if p.imu_rate_hz else None
        self._next_depth = 0.0  # sim time of the next depth image
        self._next_imu = 0.0  # sim time of the next IMU sample
        self.odom_pub = self.create_publisher(Odometry, names.ODOM, qos.RESULT)
        self.truth_pub = self.create_publisher(Vector3Stamped, names.SIM_TRUTH, qos.RESULT)
        self.clock_pub = self.create_publisher(Clock, names.CLOCK, qos.RESULT)
        self.field_pub = self.create_publisher(MarkerArray, names.SIM_FIELD, qos.LATCHED)
        cmd_type = TwistStamped if p.cmd_vel_stamped else Twist
        self.create_subscription(cmd_type, names.CMD_VEL, self._on_cmd, qos.CMD_VEL)
        self.create_subscription(line_message_type(), names.LINE, self._on_line, qos.RESULT)
        self._answered = threading.Event()
        self._cmd_after_line = threading.Event()
        self._controller_answers = False  # an armed controller answered the last frame with a cmd_vel
        self._frame_stamp: tuple[int, int] | None = None
        self._running = threading.Event()
        self._stop = threading.Event()
        self.frames = 0
        self.on_frame = None  # callback(truth, line_found) after each frame was answered (experiment runner)
        self.on_published = None  # callback((sec, nanosec)) right after each camera frame went out (soak)
        self.row_loops = 0  # times loop_row moved the robot back
        self.idle = threading.Event()
        self._pending: Simulation | None = None  # a new field, swapped in by the loop thread while paused
        self._thread = threading.Thread(target=self._loop, name="croprow-sim", daemon=True)
        self._publish_clock()
        self.publish_field()
        self.get_logger().info(
            f"scenario {self.scenario.name}: {len(self.sim.field.plants)} plants, "
            f"{self.scenario.camera.width}x{self.scenario.camera.height} @ {self.scenario.camera.rate} Hz, "
            f"lockstep {'on' if p.lockstep else 'off'}"
            + (f", aligned depth @ {p.depth_rate_hz:g} Hz" if p.depth_rate_hz else "")
            + (f", IMU @ {p.imu_rate_hz:g} Hz" if p.imu_rate_hz else ""))
        if autostart:
            self.start()

    # --- ROS callbacks ---------------------------------------------------------------------
    def _on_cmd(self, msg) -> None:
        twist = msg.twist if isinstance(msg, TwistStamped) else msg
        v, w = twist.linear.x, twist.angular.z
        if not self.sim.command(v, w):
            self.get_logger().warning(f"ignored malformed cmd_vel (v={v}, w={w})", throttle_duration_sec=2.0)
            return
        self._cmd_after_line.set()  # any command after the frame went out answers it (callback order varies)

    def _on_line(self, msg) -> None:
        if (msg.header.stamp.sec, msg.header.stamp.nanosec) == self._frame_stamp:
            try:
                self._line_found = decode_line(msg).found
            except LineMessageError:
                self._line_found = False
            self._answered.set()

    # --- simulation loop -------------------------------------------------------------------
    def start(self) -> None:
        self._running.set()
        if not self._thread.is_alive():
            self._thread.start()

    @property
    def running(self) -> bool:
        """Whether the simulation loop is publishing frames (it pauses itself at the row end)."""
        return self._running.is_set()

    def pause(self, wait: bool = True) -> None:
        self._running.clear()
        if wait and self._thread.is_alive():
            self.idle.wait(10)

    def replace(self, scenario, x: float = 0.0, lateral: float = 0.0, heading_deg: float = 0.0) -> None:
        """Drive a new field from now on, the robot at ``x`` on its central row (while paused; the
        renderer belongs to the loop's thread, so the loop swaps it in before the next frame). The
        clock goes on."""
        sim = Simulation(scenario)
        sim.reset(x, lateral, heading_deg)
        sim.time = self.sim.time
        self._pending = sim
        self.scenario = scenario

    def _swap(self) -> None:
        if self._pending is not None:
            self.sim.close()
            self.sim, self._pending = self._pending, None
            self.publish_field()

    def publish_field(self) -> None:
        """The plants in the odometry frame, latched (top-down views: ``croprow view``, rviz)."""
        self.field_pub.publish(field_markers(self.sim, to_time(self.sim.time)))

    def _publish_clock(self) -> None:
        self.clock_pub.publish(Clock(clock=to_time(self.sim.time)))

    def publish_frame(self) -> None:
        """Render and publish the camera view, camera_info, odometry and ground truth at sim time."""
        sim = self.sim
        stamp = to_time(sim.time)
        self._frame_stamp = (stamp.sec, stamp.nanosec)
        self._answered.clear()
        self._cmd_after_line.clear()
        self._line_found = False
        if self.settings["node"].camera:
            self._publish_camera(stamp)
        s = sim.robot.state
        odom = Odometry()
        odom.header.stamp = stamp
        odom.header.frame_id = names.ODOM_FRAME
        odom.child_frame_id = names.BASE_FRAME
        odom.pose.pose.position.x, odom.pose.pose.position.y = s.x - sim.start[0], s.y - sim.start[1]
        odom.pose.pose.orientation.z = math.sin(s.yaw / 2)
        odom.pose.pose.orientation.w = math.cos(s.yaw / 2)
        odom.twist.twist.linear.x, odom.twist.twist.angular.z = s.v, s.w
        self.odom_pub.publish(odom)
        truth = self.last_truth = sim.truth()
        gt = Vector3Stamped()
        gt.header.stamp = stamp
        gt.header.frame_id = names.BASE_FRAME
        gt.vector.x, gt.vector.y, gt.vector.z = truth.heading_error, truth.lateral, truth.distance
        self.truth_pub.publish(gt)
        self.frames += 1

    def _publish_camera(self, stamp: Time) -> None:
        rgb = self.sim.render()
        self.image_pub.publish(numpy_to_image(rgb, "rgb8", stamp, names.CAMERA_OPTICAL_FRAME))
        if self.on_published is not None:
            self.on_published(self._frame_stamp)
        if self.compressed_pub is not None:
            self.compressed_pub.publish(rgb_to_compressed(rgb, "jpeg", 85, stamp, names.CAMERA_OPTICAL_FRAME))
        self.info_pub.publish(camera_info(self.sim.cam, stamp))
        self._publish_depth(stamp)

    def _publish_depth(self, stamp: Time) -> None:
        rate = self.settings["node"].depth_rate_hz
        if self.depth_pub is None or self.sim.time + 1e-9 < self._next_depth:
            return
        self._next_depth = self.sim.time + 1.0 / rate
        depth = self.sim.render_depth()
        self.depth_pub.publish(numpy_to_image(depth, "16UC1", stamp, names.CAMERA_OPTICAL_FRAME))
        self.depth_info_pub.publish(camera_info(self.sim.cam, stamp))

    def _publish_imu(self) -> None:
        """Every IMU sample due by the simulation's time, stamped at its own time."""
        if self.imu_pub is None:
            return
        period = 1.0 / self.settings["node"].imu_rate_hz
        p = self.sim.scenario.imu
        while self._next_imu <= self.sim.time + 1e-9:
            accel, gyro = self.sim.imu_sample()
            self.imu_pub.publish(imu_message(accel, gyro, to_time(self._next_imu), p.accel_noise_mps2,
                                             p.gyro_noise_rps))
            self._next_imu += period

    def wait_for_answer(self) -> None:
        """Lockstep: wait for the line of the current frame and, if a row was found, the cmd_vel."""
        timeout = self.settings["node"].lockstep_timeout_s
        if self._answered.wait(timeout) and (self._line_found or self._controller_answers):
            # an armed controller answers every line, also those without a row (stops, headland turns)
            self._controller_answers = self._cmd_after_line.wait(min(timeout, 0.15))

    def advance(self, seconds: float) -> None:
        """Step the simulation (and /clock) without publishing frames."""
        substeps = 3
        for _ in range(max(1, int(round(seconds / self.period)))):
            for _ in range(substeps):
                self.sim.step(self.period / substeps, substeps=2)
                self._publish_clock()
                self._publish_imu()

    def _loop(self) -> None:
        try:
            self._run_loop()
        except Exception:
            if self.context.ok():  # a real error; during shutdown publishers may go away under us
                raise
        finally:
            self.sim.close()  # in the rendering thread

    def _run_loop(self) -> None:
        while not self._stop.is_set():
            if not self._running.is_set():
                self.idle.set()
                self._running.wait(0.1)
                continue
            self._swap()
            self.idle.clear()
            if self.settings["node"].loop_row and self.sim.row_ended:
                self.sim.rewind(self.scenario.field.row_length)
                self.row_loops += 1
            if self.settings["node"].stop_at_row_end and self.sim.row_ended:
                self._running.clear()
                self.get_logger().info("row ended: simulation paused")
                continue
            t_wall = time.monotonic()
            self.publish_frame()
            lockstep = self.settings["node"].lockstep and self.settings["node"].camera
            if lockstep:
                self.wait_for_answer()
            if self.on_frame is not None:
                self.on_frame(self.last_truth, self._line_found)
            self.advance(self.period)
            if not lockstep:
                time.sleep(max(0.0, self.period - (time.monotonic() - t_wall)))

    def close(self) -> None:
        self._stop.set()
        self._running.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5)
        else:
            self.sim.close()


def main(argv: list[str] | None = None) -> int:
    return run_node(SimNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
