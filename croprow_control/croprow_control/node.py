"""Controller node: crop-row line → cmd_vel (TwistStamped or Twist), with arming and safety stops."""
from __future__ import annotations

from dataclasses import fields

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PolygonStamped, Twist, TwistStamped
from rclpy.node import Node
from std_srvs.srv import SetBool

from croprow_msgs_py import diagnostics, names, qos
from croprow_msgs_py.line_msg import CropRowLine, LineMessageError
from croprow_msgs_py.node_main import StartupError, run_node
from croprow_msgs_py.params import Param, declare

from .law import ControlParams, RowController, SafetyMonitor, SafetyParams, row_errors


def _dataclass_params(cls) -> dict[str, Param]:
    return {f.name: Param(f.default, f.metadata.get("doc", "")) for f in fields(cls)}


PARAMS: dict[str, Param] = {
    "line_topic": Param(names.LINE, "input: crop-row line (geometry_msgs/PolygonStamped)"),
    "cmd_vel_topic": Param(names.CMD_VEL, "output velocity topic"),
    "stamped": Param(True, "publish geometry_msgs/TwistStamped (Clearpath Jazzy); false = Twist"),
    "frame_id": Param(names.BASE_FRAME, "frame_id of TwistStamped commands"),
    "armed_on_start": Param(False, "start armed; otherwise call ~/enable (std_srvs/SetBool) first"),
    "watchdog_rate": Param(20.0, "Hz of the stale-line check that publishes zero velocity", 1.0, 200.0),
    **_dataclass_params(ControlParams),
    **_dataclass_params(SafetyParams),
}


class ControllerNode(Node):
    """Follows the crop row at constant speed; stops when the line is stale, lost or weak."""

    def __init__(self) -> None:
        super().__init__(names.CONTROLLER_NODE)
        p = declare(self, PARAMS)
        try:
            self.law = RowController(ControlParams(**{f.name: p[f.name] for f in fields(ControlParams)}))
            self.safety = SafetyMonitor(SafetyParams(**{f.name: p[f.name] for f in fields(SafetyParams)}))
        except (TypeError, ValueError) as exc:
            raise StartupError(f"bad controller parameters: {exc}") from None
        self.params = p
        self.armed = bool(p["armed_on_start"])
        self.stop_reason: str | None = "disarmed" if not self.armed else None
        self._last_cmd_time: float | None = None
        msg_type = TwistStamped if p["stamped"] else Twist
        self.cmd_pub = self.create_publisher(msg_type, p["cmd_vel_topic"], qos.CMD_VEL)
        self.diag_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, qos.RESULT)
        self.create_subscription(PolygonStamped, p["line_topic"], self._on_line, qos.RESULT)
        self.create_service(SetBool, "~/enable", self._on_enable)
        self.create_timer(1.0 / p["watchdog_rate"], self._watchdog)
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(
            f"{'ARMED' if self.armed else 'disarmed (call ~/enable)'}; {p['line_topic']} → {p['cmd_vel_topic']} "
            f"({msg_type.__name__}), V* = {p['linear_speed']} m/s, α = {p['alpha']}, w1 = {p['w1']}, w2 = {p['w2']}")

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _dt(self, now: float) -> float:
        dt = 0.0 if self._last_cmd_time is None else now - self._last_cmd_time
        self._last_cmd_time = now
        return min(max(dt, 0.0), 0.5)

    def _publish(self, v: float, w: float) -> None:
        if self.params["stamped"]:
            msg = TwistStamped()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.header.frame_id = self.params["frame_id"]
            twist = msg.twist
        else:
            msg = twist = Twist()
        twist.linear.x = float(v)
        twist.angular.z = float(w)
        self.cmd_pub.publish(msg)

    def _halt(self, reason: str) -> None:
        """Zero velocity at once (a safety stop skips the acceleration limit) and say why, once."""
        if reason.split(" (")[0] != (self.stop_reason or "").split(" (")[0]:  # log each new cause once
            self.get_logger().warning(f"stopping: {reason}")
        self.stop_reason = reason
        self.law.reset()
        self._last_cmd_time = None
        self._publish(0.0, 0.0)

    def _on_line(self, msg: PolygonStamped) -> None:
        try:
            line = CropRowLine.from_msg(msg)
        except LineMessageError as exc:
            self.get_logger().warning(f"ignored line message: {exc}", throttle_duration_sec=2.0)
            return
        if not self.armed:
            return
        now = self._now()
        usable = self.safety.observe(now, line.found, line.confidence, line.stamp)
        reason = self.safety.reason_to_stop(now)
        if reason:
            self._halt(reason)
            return
        if not usable:  # a bad frame: repeat the last command until max_bad_frames is reached
            self._publish(self.law.v, self.law.w)
            return
        if self.stop_reason:
            self.get_logger().info("crop row found: following")
            self.stop_reason = None
        dtheta, dlx2 = row_errors(line.lx1, line.lx2, line.width, line.height)
        self._publish(*self.law.update(dtheta, dlx2, self._dt(now)))

    def _watchdog(self) -> None:
        if not self.armed:
            return
        reason = self.safety.reason_to_stop(self._now())
        if reason:
            self._halt(reason)

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        was = self.armed
        self.armed = bool(request.data)
        if self.armed and not was:
            self.safety = SafetyMonitor(self.safety.p)
            self.stop_reason = "armed: waiting for a crop-row line"
            self.get_logger().info("armed")
        elif was and not self.armed:
            self._halt("disarmed")
        response.success = True
        response.message = "armed" if self.armed else "disarmed"
        return response

    def _publish_diagnostics(self) -> None:
        if not self.armed:
            level, message = diagnostics.OK, "disarmed"
        elif self.stop_reason:
            level, message = diagnostics.WARN, f"stopped: {self.stop_reason}"
        else:
            level, message = diagnostics.OK, "following the crop row"
        values = {"armed": self.armed, "v": self.law.v, "w": self.law.w, "bad_frames": self.safety.bad_frames}
        self.diag_pub.publish(diagnostics.status_array(self.get_clock().now().to_msg(), "croprow: controller",
                                                       names.CONTROLLER_NODE, level, message, values))


def main(argv: list[str] | None = None) -> int:
    return run_node(ControllerNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
