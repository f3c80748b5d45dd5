"""Controller node: crop-row line (+ odometry) → cmd_vel (TwistStamped or Twist), with arming, an e-stop
input, safety stops and the whole-field mission (row end, headland turn, next row: ``mission.py``).

Every stop publishes zero velocity at once, says why in one log line and in /diagnostics; the stops
users meet are described in docs/user/stopping.md.

A managed (lifecycle) node: configure creates its topics, services and timers, activate lets it be
armed (and arms it when ``armed_on_start``), deactivate disarms it with a zero command, cleanup drops
it all. With ``managed`` false (the default) it configures and activates itself at start, so that
``ros2 run`` needs no lifecycle manager; ``croprow launch`` and the launch files start it managed, with
croprow_bringup's lifecycle manager.

It serves the FollowRow action (``names.FOLLOW_ROW``): a goal arms it and drives the mission for the
goal's rows, feedback comes at ``FEEDBACK_HZ``, cancel commands zero at once, and a stop, disarm,
deactivate or shutdown ends the goal with its code; ``goal.py`` decides, this node carries."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import ClassVar

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.action import ActionServer, CancelResponse
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.lifecycle import LifecycleNode
from rclpy.task import Future
from std_msgs.msg import Bool
from std_srvs.srv import SetBool

from croprow_interfaces.action import FollowRow
from croprow_msgs_py import diagnostics, names, qos
from croprow_msgs_py.config import setting
from croprow_msgs_py.line_msg import LINE_TYPE, LineMessageError, decode_line, line_message_type
from croprow_msgs_py.mission_msg import MISSION_TYPE, encode_mission, mission_message_type
from croprow_msgs_py.node_main import ManagedSteps, bring_up, run_node
from croprow_msgs_py.params import ParameterHandler

from .follower import LineFollower
from .goal import Code, GoalRefused, GoalRun, Outcome, mission_for_goal, refused
from .law import DISARMING, Arming, ControlParams, SafetyMonitor, SafetyParams, Stop, StopReason
from .mission import MissionParams, Pose

# Hz of FollowRow feedback, on the steady clock: a behaviour tree waits in wall time, also in the simulator
FEEDBACK_HZ = 5.0


@dataclass
class ActiveGoal:
    """The FollowRow goal being driven: its decisions, rclpy's handle, and the future its execution awaits."""

    run: GoalRun
    handle: object
    done: Future


@dataclass(frozen=True)
class ControllerSettings:
    """The node's own parameters (the law's and the safety monitor's are ControlParams and SafetyParams)."""

    # earlier names of fields: a value given by one is refused, naming the field's name now
    RENAMED: ClassVar[dict[str, str]] = {"watchdog_rate": "watchdog_rate_hz",
                                         "min_publish_rate": "min_publish_rate_hz"}
    line_topic: str = setting(names.LINE, f"input: crop-row line ({LINE_TYPE})", live=False)
    cmd_vel_topic: str = setting(names.CMD_VEL, "output velocity topic", live=False)
    odom_topic: str = setting(names.ODOM, "input: nav_msgs/Odometry that drives the row end and the headland turn; "
                                          "Clearpath Jazzy: /<namespace>/platform/odom (wheels) or "
                                          "/<namespace>/platform/odom/filtered (EKF)", live=False)
    mission_topic: str = setting(names.MISSION, f"output: mission state ({MISSION_TYPE})", live=False)
    estop_topic: str = setting(
        names.ESTOP, "input: std_msgs/Bool, true = emergency stop pressed: disarms at once, arming is refused while "
                     "it is true and needed again after. Relative: resolved in the node's namespace (Clearpath: "
                     "/a200_XXXX/platform/emergency_stop); empty = no e-stop input", live=False)
    stamped: bool = setting(True, "publish geometry_msgs/TwistStamped (Clearpath Jazzy); false = Twist", live=False)
    frame_id: str = setting(names.BASE_FRAME, "frame_id of TwistStamped commands")
    armed_on_start: bool = setting(False, "start armed (managed: arm on each activate); otherwise call ~/enable "
                                          "(std_srvs/SetBool) first", live=False)
    managed: bool = setting(False, "wait unconfigured for a lifecycle manager (lifecycle_msgs ChangeState on "
                                   "~/change_state); false: configure and activate at start", live=False)
    watchdog_rate_hz: float = setting(20.0, "Hz of the stale-line check that publishes zero velocity", 1.0, 200.0,
                                   live=False)
    min_publish_rate_hz: float = setting(
        10.0, "while armed, cmd_vel at least this often: the last command is repeated between slow lines "
              "(Clearpath's twist_mux drops an external cmd_vel after 0.5 s); the stale limit still stops it",
        1.0, 200.0, live=False)

    def __post_init__(self) -> None:
        if not 1.0 <= self.watchdog_rate_hz <= 200.0:
            raise ValueError(f"watchdog_rate_hz must be within 1..200 Hz, got {self.watchdog_rate_hz}")
        if not 1.0 <= self.min_publish_rate_hz <= self.watchdog_rate_hz:
            raise ValueError(f"min_publish_rate_hz must be within 1 Hz..watchdog_rate_hz ({self.watchdog_rate_hz} Hz), "
                             f"got {self.min_publish_rate_hz}")


class ControllerNode(ManagedSteps, LifecycleNode):
    """Follows the crop row at constant speed; stops when the line is stale, lost, weak or implausible."""

    def __init__(self) -> None:
        super().__init__(names.CONTROLLER_NODE)
        self.params = ParameterHandler(self, {"node": (ControllerSettings, ""), "control": (ControlParams, ""),
                                              "safety": (SafetyParams, ""), "mission": (MissionParams, "mission.")},
                                       self._on_params)
        self.active = False  # lifecycle state active: only then may it be armed
        self.cmd_pub = None  # the topics, services and timers exist between configure and cleanup
        self._entities: list = []
        self._action: ActionServer | None = None
        self._goal: ActiveGoal | None = None
        self._executing = 0  # goal executions not yet returned (shutdown spins until they have)
        self._reset()
        if not self.params["node"].managed:
            bring_up(self)

    def _reset(self) -> None:
        """The controller's state as at start: disarmed, nothing seen."""
        self.follower = LineFollower(self.params["control"], self.params["safety"], self.params["mission"])
        self.law, self.mission = self.follower.law, self.follower.mission
        self.pose: Pose | None = None
        self._published_state: tuple | None = None
        self.arming = Arming(False)
        self.stop: Stop | None = Stop(StopReason.DISARMED)
        self._last_cmd = (0.0, 0.0)  # what was last published, repeated by the watchdog between lines
        self._last_publish = -1e9  # node clock (sim time in the simulator: a lockstep frame gets no repeat)

    def _configure(self) -> None:
        s: ControllerSettings = self.params["node"]
        # the watchdog ticks every 1/watchdog_rate_hz: repeat at the tick that keeps min_publish_rate_hz, with
        # half a tick of slack for timer jitter (at exactly 1/min_publish_rate_hz a late tick waits one more)
        self._hold_after = 1.0 / s.min_publish_rate_hz - 0.5 / s.watchdog_rate_hz
        msg_type = TwistStamped if s.stamped else Twist
        self.cmd_pub = self.create_publisher(msg_type, s.cmd_vel_topic, qos.CMD_VEL)
        self.diag_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, qos.RESULT)
        self.mission_pub = self.create_publisher(mission_message_type(), s.mission_topic, qos.LATCHED)
        self._entities = [self.cmd_pub, self.diag_pub, self.mission_pub,
                          self.create_subscription(line_message_type(), s.line_topic, self._on_line, qos.RESULT),
                          self.create_subscription(Odometry, s.odom_topic, self._on_odom, qos.RESULT)]
        if s.estop_topic:
            # Clearpath's platform driver publishes platform/emergency_stop with SensorDataQoS (best effort,
            # volatile) at its MCU rate: a reliable or transient-local subscription would never match it.
            # Best effort + volatile matches every publisher (reliable and latched ones too); a lost sample is
            # replaced by the next. A one-shot latched publisher started before this node is not seen.
            self._entities.append(self.create_subscription(Bool, s.estop_topic, self._on_estop, qos.ESTOP))
        self._entities += [self.create_service(SetBool, "~/enable", self._on_enable),
                           self.create_timer(1.0 / s.watchdog_rate_hz, self._watchdog),
                           self.create_timer(1.0, self._publish_diagnostics),
                           self.create_timer(1.0 / FEEDBACK_HZ, self._goal_tick,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))]
        # an async execute callback awaits the goal's end: the single-threaded executor spins on meanwhile
        self._action = ActionServer(self, FollowRow, names.FOLLOW_ROW, self._execute_goal,
                                    cancel_callback=self._on_cancel)
        c, m = self.law.p, self.mission.p
        self.get_logger().info(
            f"configured: {s.line_topic} + {s.odom_topic} → "
            f"{s.cmd_vel_topic} ({msg_type.__name__}), law {c.law}, V* = {c.linear_speed_mps} m/s, α = {c.alpha}, "
            f"w1 = {c.w1}, w2 = {c.w2}; at the row end: {m.at_row_end}; e-stop input "
            f"{self.resolve_topic_name(s.estop_topic) if s.estop_topic else 'none'}; " + (
                f"outages over {self.safety.p.rearm_after_s:g} s disarm" if self.safety.p.rearm_after_s > 0
                else "outages never disarm"))
        self._publish_mission()

    def _activate(self) -> None:
        self.active = True
        if self.params["node"].armed_on_start:
            refused = self.arming.arm()
            if refused:
                self.get_logger().warning(f"active; arming on start {refused}")
            else:
                self.stop = None
        self.get_logger().info("active: ARMED" if self.armed else "active: disarmed (call ~/enable)")
        self._publish_mission()

    def _deactivate(self) -> None:
        """Zero velocity, disarmed, and the zero acknowledged before the transition ends."""
        self.active = False
        self.stop_and_disarm(Stop(StopReason.DISARMED, "deactivated"))  # ends a goal (CODE_DISARMED)
        self.cmd_pub.wait_for_all_acked(Duration(seconds=1.0))

    def _drop(self) -> None:
        """Destroy the topics, services and timers of ``_configure``; the state as at start."""
        if self._goal is not None:
            self._end_goal(Outcome(Code.DISARMED, "the controller was cleaned up", self.mission.rows_done,
                                   self._goal.run.distance_m))
        if self._action is not None:
            self._action.destroy()
            self._action = None
        self.destroy_entities(self._entities)
        self._entities, self.cmd_pub, self.active = [], None, False
        self._reset()

    def _shut_down(self) -> None:
        if self.cmd_pub is not None:
            self.before_shutdown("lifecycle shutdown", spin=False)  # inside a service callback
        self._drop()

    def _recover(self) -> None:
        """A failed transition: zero velocity if it can, then unconfigured."""
        if self.cmd_pub is not None:
            self.stop_and_disarm(Stop(StopReason.DISARMED, "lifecycle error"))
        self._drop()

    @property
    def armed(self) -> bool:
        return self.arming.armed

    def _on_params(self, group: str, value) -> None:
        if group == "control":
            self.law.p = value
        elif group == "safety":
            self.follower.safety.p = value
        elif group == "mission":
            self.mission.p = value if self._goal is None else self._goal.run.over(value)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    @property
    def safety(self) -> SafetyMonitor:
        return self.follower.safety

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
        self._last_cmd = (float(v), float(w))
        self._last_publish = self._now()

    def _halt(self, stop: Stop) -> None:
        """Zero velocity at once (a safety stop skips the acceleration limit) and say why, once per cause."""
        if self.stop is None or stop.reason != self.stop.reason:
            self.get_logger().warning(f"stopping: {stop}")
        self.stop = stop
        self.follower.halt()
        self._publish(0.0, 0.0)
        if self._goal is not None:
            outcome = self._goal.run.stopped(stop, self.mission.state, self.mission.rows_done, self.mission.reason,
                                             self._odom_fresh())
            if outcome is not None:
                self._end_goal(outcome, stop)

    def stop_and_disarm(self, stop: Stop) -> None:
        """Disarm, command zero velocity and say why: what disarm, the e-stop, a latched outage and
        shutdown do (a lifecycle node's on_deactivate would call this). Publishes one zero: a disarmed
        controller stays silent after it, so that twist_mux hands the base to the joystick. Unconfigured
        (no topics yet) it only disarms."""
        self.arming.disarm(stop)
        if self.cmd_pub is None:
            self.stop = stop
            return
        self._halt(stop)
        self._publish_mission()

    def before_shutdown(self, why: str, spin: bool = True) -> None:
        """Called by node_main before rclpy shuts down: zero velocity, then wait until the subscribers have
        acknowledged it (a process that exits at once can take its last sample with it). A FollowRow goal
        is aborted; ``spin``: the executor is not spinning, spin it until the client has the result."""
        self.stop_and_disarm(Stop(StopReason.SHUTDOWN, why))
        if self.cmd_pub is None:
            return
        if self._executing and spin and self.executor is not None:
            end, settle = time.monotonic() + 1.0, None
            while time.monotonic() < end and (settle is None or time.monotonic() < settle):
                self.executor.spin_once(timeout_sec=0.02)  # the result to the client's get_result
                if not self._executing and settle is None:
                    settle = time.monotonic() + 0.2
        self._publish_diagnostics()
        for pub in (self.cmd_pub, self.mission_pub, self.diag_pub):
            pub.wait_for_all_acked(Duration(seconds=1.0))

    def _stop_for(self, stop: Stop) -> None:
        if stop.reason in DISARMING:
            self.stop_and_disarm(stop)
        else:
            self._halt(stop)

    def _on_odom(self, msg: Odometry) -> None:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        values = (p.x, p.y, q.x, q.y, q.z, q.w)
        if not all(math.isfinite(v) for v in values):
            self.get_logger().warning("ignored odometry with non-finite pose", throttle_duration_sec=2.0)
            return
        yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self.pose = Pose(p.x, p.y, yaw, stamp if stamp > 0 else self._now())
        if self._goal is not None:
            self._goal.run.odometry(p.x, p.y)

    def _on_line(self, msg) -> None:
        try:
            line = decode_line(msg)
        except LineMessageError as exc:
            self.get_logger().warning(f"ignored line message: {exc}", throttle_duration_sec=2.0)
            if self.armed:
                self._halt(Stop(StopReason.IMPLAUSIBLE, str(exc)))
            return
        if not self.armed:
            return
        stop, cmd = self.follower.step(self._now(), line, self.pose)
        if stop:
            self._stop_for(stop)
            self._publish_mission()
            return
        self._publish_mission()
        if cmd.stop:
            self._halt(cmd.stop)
            return
        if self.stop:
            self.get_logger().info(f"moving: {self.mission.reason}")
            self.stop = None
        self._publish(cmd.v, cmd.w)

    def _watchdog(self) -> None:
        if not self.armed:
            return
        now = self._now()
        stop = self.follower.safety_stop(now)
        if stop is None and self.mission.needs_odometry and (
                self.pose is None or now - self.pose.stamp > self.mission.p.odom_timeout_s):
            stop = Stop(StopReason.ODOM_LOST, f"needed in {self.mission.state.value}")
        if stop:
            self._stop_for(stop)
        elif now - self._last_publish >= self._hold_after:
            self._publish(*self._last_cmd)  # lines come slowly: hold the command (a stop stays zero)

    def _mission_values(self) -> dict:
        m, pose = self.mission, self.pose
        fresh = pose if pose is not None and self._now() - pose.stamp <= m.p.odom_timeout_s else None
        to_end, along, spacing = m.to_end(fresh), m.along_row(fresh), m.spacing()
        return {"state": m.state.name, "reason": m.reason, "rows_done": m.rows_done, "turns": m.turns,
                "at_row_end": m.p.at_row_end, "along_row_m": None if along is None else round(along, 3),
                "to_row_end_m": None if to_end is None else round(to_end, 3),
                "row_spacing_m": None if spacing is None else round(spacing, 3),
                "stop_reason": self.stop.reason.name if self.stop else ""}

    def _publish_mission(self, always: bool = False) -> None:
        """The mission state on its topic when state, reason or stop changed (latched), and once a second."""
        key = (self.mission.state, self.mission.reason, self.stop.reason if self.stop else None, self.armed)
        if key == self._published_state and not always:
            return
        self._published_state = key
        self.mission_pub.publish(encode_mission({"armed": self.armed, **self._mission_values()},
                                                stamp=self.get_clock().now().to_msg()))

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        if not request.data:
            self.stop_and_disarm(Stop(StopReason.DISARMED, "~/enable false"))  # a zero even when disarmed
            response.success, response.message = True, "disarmed"
            return response
        if self.armed:
            response.success, response.message = True, "armed (already)"
            return response
        why = self._arm()
        response.success, response.message = why is None, why or "armed"
        return response

    def _arm(self) -> str | None:
        """Arm and start a new mission; returns why arming was refused, or None."""
        refused = self.arming.arm() if self.active else "refused: inactive (lifecycle): activate it first"
        if refused:
            self.get_logger().warning(f"arming {refused}")
            return refused
        self.follower.rearm()
        self.stop = Stop(StopReason.NO_LINE, "armed")
        self.get_logger().info("armed")
        self._publish_mission()
        return None

    # --- the FollowRow action -------------------------------------------------------------
    def _odom_fresh(self) -> bool:
        return self.pose is not None and self._now() - self.pose.stamp <= self.mission.p.odom_timeout_s

    def _start_goal(self, handle) -> Outcome | None:
        """Arm and drive the mission for the goal; the outcome when it is refused. A second goal is refused
        while one runs (a behaviour tree cancels the first: preempting would turn a half-driven row into
        a new mission without the robot having stopped)."""
        g = handle.request
        if self._goal is not None:
            return refused(f"a FollowRow goal is active ({self._goal.run.rows} row(s), "
                           f"{self._goal.run.params.at_row_end}): cancel it first")
        try:
            params = mission_for_goal(self.params["mission"], int(g.rows), g.at_row_end, g.first_turn)
        except GoalRefused as exc:
            return refused(str(exc))
        previous = self.mission.p
        self.mission.p = params
        why = self._arm()  # a controller already armed by ~/enable starts the goal's mission afresh
        if why is not None:
            self.mission.p = previous
            return refused(why.removeprefix("refused: "))
        self._goal = ActiveGoal(GoalRun(int(g.rows), params, self._now()), handle, Future())
        self.get_logger().info(f"FollowRow goal: {g.rows} row(s), at the row end {params.at_row_end}"
                               + (f" (first turn {params.first_turn})" if params.at_row_end == "serpentine" else ""))
        return None

    def _end_goal(self, outcome: Outcome, stop: Stop | None = None) -> None:
        """The goal ended: disarmed with zero velocity (it stays stopped), the parameters' mission again,
        the goal's final state now (cancel: once rclpy has it canceling, in ``_execute_goal``)."""
        goal, self._goal = self._goal, None
        self.mission.p = self.params["mission"]
        self.get_logger().info(f"FollowRow goal {outcome.code.name}: {outcome.reason}")
        if self.armed:
            self.stop_and_disarm(stop if stop is not None and stop.reason is not StopReason.ROW_END
                                 else Stop(StopReason.DISARMED, f"FollowRow goal {outcome.code.name.lower()}"))
        if goal.handle.is_active and outcome.code is not Code.CANCELED:
            goal.handle.succeed() if outcome.code is Code.DONE else goal.handle.abort()
        goal.done.set_result(outcome)

    async def _execute_goal(self, handle) -> FollowRow.Result:
        self._executing += 1
        try:
            outcome = self._start_goal(handle)
            if outcome is None:
                outcome = await self._goal.done
            else:
                self.get_logger().warning(f"FollowRow goal {outcome.reason}")
                handle.abort()
            if outcome.code is Code.CANCELED and handle.is_active:
                handle.canceled()
        finally:
            self._executing -= 1
        return FollowRow.Result(rows_completed=outcome.rows_completed, distance_m=outcome.distance_m,
                                code=int(outcome.code), reason=outcome.reason)

    def _on_cancel(self, handle) -> CancelResponse:
        goal = self._goal
        if goal is None or goal.handle is not handle:
            return CancelResponse.REJECT  # ended already
        self._end_goal(goal.run.cancel(self.mission.rows_done))  # zero velocity at once
        return CancelResponse.ACCEPT

    def _goal_tick(self) -> None:
        """FollowRow feedback while a goal runs, and its end when the mission got there between stops."""
        goal = self._goal
        if goal is None:
            return
        m = self.mission
        outcome = goal.run.tick(self._now(), self.stop, m.state, m.rows_done, m.reason, self._odom_fresh())
        if outcome is not None:
            self._end_goal(outcome)
            return
        line = self.follower.last_line
        if line is not None and self._now() - line.stamp > self.safety.p.stale_timeout_s:
            line = None
        to_end = m.to_end(self.pose if self._odom_fresh() else None)
        f = goal.run.feedback(m.state, m.rows_done, line, to_end)
        goal.handle.publish_feedback(FollowRow.Feedback(
            state=f.state, row_index=f.row_index, distance_m=f.distance_m, lateral_error_m=f.lateral_error_m,
            heading_error_rad=f.heading_error_rad, to_row_end_m=f.to_row_end_m))

    def _on_estop(self, msg: Bool) -> None:
        pressed = bool(msg.data)
        was = self.arming.estop
        stop = self.arming.set_estop(pressed)
        if stop is not None:
            self.stop_and_disarm(stop)
        elif was and not pressed:
            self.stop = self.arming.why if not self.armed else self.stop
            self.get_logger().info("emergency stop released; the robot stays disarmed until ~/enable")
            self._publish_mission()

    def _publish_diagnostics(self) -> None:
        why = self.arming.why or self.stop
        if not self.armed and why is not None and why.reason in (StopReason.ESTOP, StopReason.LATCHED):
            level, message = diagnostics.WARN, f"disarmed: {why}"  # not what the operator asked for
        elif not self.armed and why is not None and why.reason is not StopReason.DISARMED:
            level, message = diagnostics.OK, f"disarmed: {why}"  # shutting down
        elif not self.armed:
            level, message = diagnostics.OK, f"disarmed ({why.detail})" if why and why.detail else "disarmed"
        elif self.stop and self.stop.reason is StopReason.ROW_END:
            level, message = diagnostics.OK, f"stopped: {self.stop}"
        elif self.stop:
            level, message = diagnostics.WARN, f"stopped: {self.stop}"
        else:
            level, message = diagnostics.OK, f"{self.mission.state.value}: {self.mission.reason}"
        estop = self.arming.estop
        values = {"armed": self.armed, "v": self.law.v, "w": self.law.w, "bad_frames": self.safety.bad_frames,
                  "estop": "unknown" if estop is None else ("pressed" if estop else "released"),
                  "outage_s": self.safety.outage_s(self._now()), "rearm_after_s": self.safety.p.rearm_after_s,
                  **self._mission_values()}
        self._publish_mission(always=True)
        self.diag_pub.publish(diagnostics.status_array(self.get_clock().now().to_msg(), "croprow: controller",
                                                       names.CONTROLLER_NODE, level, message, values))


def main(argv: list[str] | None = None) -> int:
    return run_node(ControllerNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
