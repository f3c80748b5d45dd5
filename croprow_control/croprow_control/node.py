"""Controller node: crop-row line → cmd_vel (TwistStamped or Twist), with arming and safety stops."""
from __future__ import annotations

from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PolygonStamped, Twist, TwistStamped
from rclpy.node import Node
from std_srvs.srv import SetBool

from croprow_msgs_py import diagnostics, names, qos
from croprow_msgs_py.config import setting
from croprow_msgs_py.line_msg import LineMessageError, line_from_msg
from croprow_msgs_py.node_main import run_node
from croprow_msgs_py.params import ParameterHandler

from .law import ControlParams, RowController, SafetyMonitor, SafetyParams, Stop, StopReason, usable


@dataclass(frozen=True)
class ControllerSettings:
    """The node's own parameters (the law's and the safety monitor's are ControlParams and SafetyParams)."""

    line_topic: str = setting(names.LINE, "input: crop-row line (geometry_msgs/PolygonStamped)", live=False)
    cmd_vel_topic: str = setting(names.CMD_VEL, "output velocity topic", live=False)
    stamped: bool = setting(True, "publish geometry_msgs/TwistStamped (Clearpath Jazzy); false = Twist", live=False)
    frame_id: str = setting(names.BASE_FRAME, "frame_id of TwistStamped commands")
    armed_on_start: bool = setting(False, "start armed; otherwise call ~/enable (std_srvs/SetBool) first",
                                   live=False)
    watchdog_rate: float = setting(20.0, "Hz of the stale-line check that publishes zero velocity", 1.0, 200.0,
                                   live=False)

    def __post_init__(self) -> None:
        if not 1.0 <= self.watchdog_rate <= 200.0:
            raise ValueError(f"watchdog_rate must be within 1..200 Hz, got {self.watchdog_rate}")


class ControllerNode(Node):
    """Follows the crop row at constant speed; stops when the line is stale, lost, weak or implausible."""

    def __init__(self) -> None:
        super().__init__(names.CONTROLLER_NODE)
        self.params = ParameterHandler(self, {"node": (ControllerSettings, ""), "control": (ControlParams, ""),
                                              "safety": (SafetyParams, "")}, self._on_params)
        s: ControllerSettings = self.params["node"]
        self.law = RowController(self.params["control"])
        self.safety = SafetyMonitor(self.params["safety"])
        self.armed = s.armed_on_start
        self.stop: Stop | None = None if self.armed else Stop(StopReason.DISARMED)
        self._last_cmd_time: float | None = None
        msg_type = TwistStamped if s.stamped else Twist
        self.cmd_pub = self.create_publisher(msg_type, s.cmd_vel_topic, qos.CMD_VEL)
        self.diag_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, qos.RESULT)
        self.create_subscription(PolygonStamped, s.line_topic, self._on_line, qos.RESULT)
        self.create_service(SetBool, "~/enable", self._on_enable)
        self.create_timer(1.0 / s.watchdog_rate, self._watchdog)
        self.create_timer(1.0, self._publish_diagnostics)
        c = self.law.p
        self.get_logger().info(
            f"{'ARMED' if self.armed else 'disarmed (call ~/enable)'}; {s.line_topic} → {s.cmd_vel_topic} "
            f"({msg_type.__name__}), law {c.law}, V* = {c.linear_speed} m/s, α = {c.alpha}, w1 = {c.w1}, w2 = {c.w2}")

    def _on_params(self, group: str, value) -> None:
        if group == "control":
            self.law.p = value
        elif group == "safety":
            self.safety.p = value

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _dt(self, now: float) -> float:
        dt = 0.0 if self._last_cmd_time is None else now - self._last_cmd_time
        self._last_cmd_time = now
        return min(max(dt, 0.0), 0.5)

    def _publish(self, v: float, w: float) -> None:
        if self.cmd_pub.msg_type is TwistStamped:
            msg = TwistStamped()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.header.frame_id = self.params["node"].frame_id
            twist = msg.twist
        else:
            msg = twist = Twist()
        twist.linear.x = float(v)
        twist.angular.z = float(w)
        self.cmd_pub.publish(msg)

    def _halt(self, stop: Stop) -> None:
        """Zero velocity at once (a safety stop skips the acceleration limit) and say why, once per cause."""
        if self.stop is None or stop.reason != self.stop.reason:
            self.get_logger().warning(f"stopping: {stop}")
        self.stop = stop
        self.law.reset()
        self._last_cmd_time = None
        self._publish(0.0, 0.0)

    def _on_line(self, msg: PolygonStamped) -> None:
        try:
            line = line_from_msg(msg)
        except LineMessageError as exc:
            self.get_logger().warning(f"ignored line message: {exc}", throttle_duration_sec=2.0)
            if self.armed:
                self._halt(Stop(StopReason.IMPLAUSIBLE, str(exc)))
            return
        if not self.armed:
            return
        now = self._now()
        good = self.safety.observe(now, line, usable(line, self.law.p))
        stop = self.safety.reason_to_stop(now)
        if stop:
            self._halt(stop)
            return
        if not good:  # a bad frame: repeat the last command until max_bad_frames is reached
            self._publish(self.law.v, self.law.w)
            return
        if self.stop:
            self.get_logger().info("crop row found: following")
            self.stop = None
        self._publish(*self.law.follow(line, self._dt(now)))

    def _watchdog(self) -> None:
        if not self.armed:
            return
        stop = self.safety.reason_to_stop(self._now())
        if stop:
            self._halt(stop)

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        was = self.armed
        self.armed = bool(request.data)
        if self.armed and not was:
            self.safety = SafetyMonitor(self.safety.p)
            self.stop = Stop(StopReason.NO_LINE, "armed")
            self.get_logger().info("armed")
        elif was and not self.armed:
            self._halt(Stop(StopReason.DISARMED))
        response.success = True
        response.message = "armed" if self.armed else "disarmed"
        return response

    def _publish_diagnostics(self) -> None:
        if not self.armed:
            level, message = diagnostics.OK, "disarmed"
        elif self.stop:
            level, message = diagnostics.WARN, f"stopped: {self.stop}"
        else:
            level, message = diagnostics.OK, "following the crop row"
        values = {"armed": self.armed, "v": self.law.v, "w": self.law.w, "bad_frames": self.safety.bad_frames,
                  "stop_reason": self.stop.reason.name if self.stop else ""}
        self.diag_pub.publish(diagnostics.status_array(self.get_clock().now().to_msg(), "croprow: controller",
                                                       names.CONTROLLER_NODE, level, message, values))


def main(argv: list[str] | None = None) -> int:
    return run_node(ControllerNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
