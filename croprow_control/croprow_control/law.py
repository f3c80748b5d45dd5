"""Row-following control laws and safety logic; no ROS.

``law`` selects one (the same speed limits, acceleration limits and safety stops apply to all):

* ``paper`` — de Silva et al. 2023, Eq. 5, on the image line:  ω = α · (w1 · Δθ + w2 · ΔLx2);
* ``curve`` — on the row fitted as a curve on the ground: curvature feed-forward plus feedback on
  the lateral offset d and heading ψ at the robot,  ω = v·κ + k_heading·ψ + k_offset·d.
  Linearised (ė_y = v·e_ψ, ė_ψ = ω − v·κ) the errors obey ë + k_heading·ė + k_offset·v·e = 0;
* ``pursuit`` — pure pursuit of the fitted curve:  ω = 2·v·y_L / L², y_L the curve's lateral
  position at distance L = ``lookahead_m`` ahead.

with Δθ = ``CropRowLine.theta_rad`` and ΔLx2 = ``CropRowLine.offset`` (fraction of the width); both
are positive when the robot should turn left, and ω follows REP-103 (positive = counter-clockwise).
The one sign convention is documented in ``croprow_msgs_py/line.py``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import ClassVar

from croprow_msgs_py.config import setting
from croprow_msgs_py.line import STALE_AFTER_S, CropRowLine

LAWS = ("paper", "curve", "pursuit")


@dataclass(frozen=True)
class ControlParams:
    # earlier names of fields: a value given by one is refused, naming the field's name now
    RENAMED: ClassVar[dict[str, str]] = {"lookahead": "lookahead_m", "linear_speed": "linear_speed_mps",
                                         "max_linear": "max_linear_mps", "max_angular": "max_angular_radps",
                                         "max_linear_accel": "max_linear_accel_mps2",
                                         "max_angular_accel": "max_angular_accel_radps2"}

    law: str = setting("curve", "control law: paper (image line, Eq. 5), curve (ground curve: curvature "
                                "feed-forward + offset/heading feedback), pursuit (pure pursuit of the curve)")
    k_heading: float = setting(4.5, "curve law: ω per rad of heading error (1/s)", 0.0, 100.0)
    k_offset: float = setting(3.0, "curve law: ω per m of lateral offset (1/(m·s))", 0.0, 100.0)
    curvature_feedforward: float = setting(1.0, "curve law: share of v·κ fed forward (0 = off)", 0.0, 2.0)
    lookahead_m: float = setting(1.6, "pursuit law: look-ahead distance L (m)", 0.2, 10.0)
    min_curve_confidence: float = setting(0.3, "curve/pursuit laws: a fit below this counts as a bad frame",
                                          0.0, 1.0)
    alpha: float = setting(3.0, "proportional gain α (rad/s per unit error)")
    w1: float = setting(1.0, "weight of the angle error Δθ (rad)")
    w2: float = setting(2.5, "weight of the offset error ΔLx2 (fraction of width)")
    linear_speed_mps: float = setting(0.4, "constant forward speed V* (m/s)")
    ki: float = setting(0.0, "integral gain on the combined error (0 = P only, as the paper)")
    kd: float = setting(0.0, "derivative gain on the combined error")
    integral_limit: float = setting(0.5, "anti wind-up bound of the integral term")
    input_lowpass: float = setting(0.0, "weight of the previous filtered input, 0 = no filter, 0.9 = heavy smoothing")
    max_linear_mps: float = setting(1.0, "|v| limit (Husky A200: 1.0 m/s)")
    max_angular_radps: float = setting(1.0, "|ω| limit (rad/s)")
    max_linear_accel_mps2: float = setting(1.0, "|dv/dt| limit (m/s²)")
    max_angular_accel_radps2: float = setting(1.0, "|dω/dt| limit (rad/s²)")

    def __post_init__(self) -> None:
        bad = [n for n in ("max_linear_mps", "max_angular_radps", "max_linear_accel_mps2", "max_angular_accel_radps2",
                           "lookahead_m") if not getattr(self, n) > 0]
        if self.law not in LAWS:
            bad.append(f"law (one of {', '.join(LAWS)})")
        if not 0 <= self.input_lowpass < 1:
            bad.append("input_lowpass")
        if bad:
            raise ValueError(f"invalid control parameter(s): {', '.join(bad)}")


def _clamp(x: float, lim: float) -> float:
    return max(-lim, min(lim, x))


def rate_limit(previous: float, target: float, max_rate: float, dt: float) -> float:
    """Move from ``previous`` towards ``target`` by at most max_rate·dt."""
    step = max_rate * max(dt, 0.0)
    return previous + _clamp(target - previous, step)


def curve_law(v: float, offset: float, heading: float, curvature: float, p: ControlParams) -> float:
    """ω of the ``curve`` law (signs of croprow_msgs_py/line.py: all positive → turn left)."""
    return p.curvature_feedforward * v * curvature + p.k_heading * heading + p.k_offset * offset


def pursuit_law(v: float, offset: float, heading: float, curvature: float, lookahead_m: float) -> float:
    """ω of pure pursuit of y(x) = d + tan(ψ)·x + κ·x²/2 at the point ``lookahead_m`` m from the robot."""
    slope = math.tan(heading)
    x = lookahead_m
    for _ in range(3):  # the curve point at distance L: x² + y(x)² = L²
        y = offset + slope * x + 0.5 * curvature * x * x
        x = math.sqrt(max(lookahead_m ** 2 - y * y, 0.25 * lookahead_m ** 2))
    y = offset + slope * x + 0.5 * curvature * x * x
    return 2.0 * v * y / (lookahead_m ** 2)


def usable(line: CropRowLine, p: ControlParams) -> bool:
    """Whether the law in use can steer by this line (the curve laws need a confident ground curve)."""
    if p.law == "paper":
        return line.found
    return line.has_curve and line.curve_confidence >= p.min_curve_confidence


class RowController:
    """Stateful law: filtered inputs, the chosen law (paper: P(ID) on e = w1·Δθ + w2·ΔLx2), speed and
    acceleration limits."""

    def __init__(self, params: ControlParams = ControlParams()) -> None:
        self.p = params
        self.reset()

    def reset(self) -> None:
        self._filtered: tuple[float, float] | None = None
        self._integral = 0.0
        self._prev_error: float | None = None
        self.v = 0.0
        self.w = 0.0

    def target(self, dtheta: float, dlx2: float, dt: float) -> tuple[float, float]:
        """Unlimited (v, ω) for one measurement; updates filter and integral state."""
        p = self.p
        if self._filtered is None or p.input_lowpass == 0:
            self._filtered = (dtheta, dlx2)
        else:
            k = p.input_lowpass
            self._filtered = (k * self._filtered[0] + (1 - k) * dtheta, k * self._filtered[1] + (1 - k) * dlx2)
        e = p.w1 * self._filtered[0] + p.w2 * self._filtered[1]
        self._integral = _clamp(self._integral + e * dt, p.integral_limit)
        de = 0.0 if self._prev_error is None or dt <= 0 else (e - self._prev_error) / dt
        self._prev_error = e
        return p.linear_speed_mps, p.alpha * e + p.ki * self._integral + p.kd * de

    def update(self, dtheta: float, dlx2: float, dt: float) -> tuple[float, float]:
        """(v, ω) of the paper's law to command now, within the speed and acceleration limits."""
        v_t, w_t = self.target(dtheta, dlx2, dt)
        return self.limited(v_t, w_t, dt)

    def follow(self, line: CropRowLine, dt: float) -> tuple[float, float]:
        """(v, ω) of the chosen law for a usable line, within the speed and acceleration limits."""
        p = self.p
        if p.law == "paper":
            return self.update(line.theta_rad, line.offset, dt)
        v = max(self.v, 0.0)  # the speed the robot has now: feed-forward and pursuit scale with it
        args = (line.row_offset_m, line.row_heading_rad, line.row_curvature)
        if p.law == "curve":
            w = curve_law(v, *args, p)
        else:
            w = pursuit_law(max(v, 0.1), *args, p.lookahead_m)
        return self.limited(p.linear_speed_mps, w, dt)

    def stop(self, dt: float) -> tuple[float, float]:
        """Decelerate towards zero within the limits (used when the line is lost or stale)."""
        self._prev_error = None
        return self.limited(0.0, 0.0, dt)

    def limited(self, v_t: float, w_t: float, dt: float) -> tuple[float, float]:
        """Command (v_t, w_t) within the speed and acceleration limits, from the last command."""
        p = self.p
        self.v = rate_limit(self.v, _clamp(v_t, p.max_linear_mps), p.max_linear_accel_mps2, dt)
        self.w = rate_limit(self.w, _clamp(w_t, p.max_angular_radps), p.max_angular_accel_radps2, dt)
        return self.v, self.w


@dataclass(frozen=True)
class SafetyParams:
    # earlier names of fields: a value given by one is refused, naming the field's name now
    RENAMED: ClassVar[dict[str, str]] = {"stale_timeout": "stale_timeout_s"}

    stale_timeout_s: float = setting(STALE_AFTER_S, "seconds without a line before stopping", 0.01, 10.0)
    min_confidence: float = setting(0.1, "lines below this confidence count as bad", 0.0, 1.0)
    max_bad_frames: int = setting(5, "consecutive lost/low-confidence lines before stopping", 1, 1000)
    rearm_after_s: float = setting(
        2.0, "a stop for a stale, lost or implausible line that lasts longer than this disarms the robot: it "
             "stays stopped when the line comes back until it is armed again (~/enable); shorter outages resume "
             "on their own. 0 = never disarm, always resume when the line is back (the simulator's default)",
        0.0, 3600.0)

    def __post_init__(self) -> None:
        if not (self.stale_timeout_s > 0 and 0 <= self.min_confidence <= 1 and self.max_bad_frames >= 1):
            raise ValueError("invalid safety parameter(s): stale_timeout_s > 0, min_confidence within 0..1, "
                             f"max_bad_frames >= 1 (got {self.stale_timeout_s}, {self.min_confidence}, "
                             f"{self.max_bad_frames})")
        if not (math.isfinite(self.rearm_after_s) and self.rearm_after_s >= 0):
            raise ValueError(f"invalid safety parameter: rearm_after_s must be >= 0 s (0 = never latch), "
                             f"got {self.rearm_after_s}")


class StopReason(Enum):
    """Why the controller commands zero velocity."""

    DISARMED = "disarmed"
    ESTOP = "emergency stop pressed"
    NO_LINE = "no crop-row line received yet"
    STALE = "crop-row line is stale"
    LOST = "crop row lost or low confidence"
    IMPLAUSIBLE = "implausible crop-row line"
    LATCHED = "latched after a long outage of the line: arm again (~/enable)"
    ODOM_LOST = "odometry lost or stale"
    ROW_END = "at the row end"
    SHUTDOWN = "shutting down"


# the stops that end an outage of the line on their own (and so may latch when they last)
OUTAGES = (StopReason.STALE, StopReason.LOST, StopReason.IMPLAUSIBLE)
# the stops after which the robot stays disarmed until it is armed again
DISARMING = (StopReason.DISARMED, StopReason.ESTOP, StopReason.LATCHED, StopReason.SHUTDOWN)


@dataclass(frozen=True)
class Stop:
    reason: StopReason
    detail: str = ""

    def __str__(self) -> str:
        return f"{self.reason.value} ({self.detail})" if self.detail else self.reason.value


class SafetyMonitor:
    """Decides whether the robot may move, from the lines it is given; says why not.

    An outage (stale, lost or implausible line) that lasts longer than ``rearm_after_s`` latches: from
    then on the answer is a LATCHED stop, whatever lines come, until the monitor is replaced (the
    node makes a new one when the robot is armed again).
    """

    def __init__(self, params: SafetyParams = SafetyParams()) -> None:
        self.p = params
        self.last_time: float | None = None
        self.bad_frames = 0
        self.implausible: str | None = None
        self.outage_since: float | None = None  # when the current outage's stop began
        self.latched: Stop | None = None

    def observe(self, now: float, line: CropRowLine, steerable: bool | None = None) -> bool:
        """Record a line; returns whether it is usable for control.

        Age is measured from the source image's stamp (same clock as ``now``) so that perception
        latency counts against the stale timeout; an unstamped line counts from ``now``. An
        implausible line (``CropRowLine.problem``, or stamped in the future) stops the robot at once
        and does not count as a fresh line: anyone on the graph can publish on the line topic.
        ``steerable``: whether the control law can use the line (default: a row was found).
        """
        stamp = line.stamp
        problem = line.problem()
        if problem is None and stamp > now + self.p.stale_timeout_s:
            problem = f"stamped {stamp - now:.2f} s in the future"
        if problem is not None:
            self.implausible = problem
            self.bad_frames += 1
            return False
        self.implausible = None
        self.last_time = stamp if stamp > 0 else now
        steerable = line.found if steerable is None else steerable
        good = steerable and line.confidence >= self.p.min_confidence
        self.bad_frames = 0 if good else self.bad_frames + 1
        return good

    def _line_stop(self, now: float) -> Stop | None:
        if self.implausible is not None:
            return Stop(StopReason.IMPLAUSIBLE, self.implausible)
        if self.last_time is None:
            return Stop(StopReason.NO_LINE)
        age = now - self.last_time
        if age > self.p.stale_timeout_s:
            return Stop(StopReason.STALE, f"{age:.2f} s old > {self.p.stale_timeout_s:.2f} s")
        if self.bad_frames >= self.p.max_bad_frames:
            return Stop(StopReason.LOST, f"{self.bad_frames} frames")
        return None

    def reason_to_stop(self, now: float, blind: bool = False) -> Stop | None:
        """None when moving is allowed, else the reason. ``blind``: a lost row is no reason to stop
        (the mission drives without one, in a headland turn) and no outage."""
        if self.latched is not None:
            return self.latched
        stop = self._line_stop(now)
        if stop is not None and stop.reason is StopReason.LOST and blind:
            stop = None
        if stop is None or stop.reason not in OUTAGES:
            self.outage_since = None
            return stop
        if self.outage_since is None:
            self.outage_since = now
        lasted = now - self.outage_since
        if 0 < self.p.rearm_after_s < lasted:
            self.latched = Stop(StopReason.LATCHED, f"{stop.reason.value} for {lasted:.1f} s > "
                                                    f"rearm_after_s {self.p.rearm_after_s:g} s")
            return self.latched
        return stop

    def outage_s(self, now: float) -> float:
        """How long the current outage has lasted (0 without one)."""
        return 0.0 if self.outage_since is None else max(now - self.outage_since, 0.0)


class Arming:
    """Whether the robot may drive at all (no ROS): the operator's arm and disarm, the e-stop input and
    the stops that disarm (a latched outage, shutdown). Every way out of "armed" needs a new arm."""

    def __init__(self, armed: bool = False) -> None:
        self.armed = armed
        self.estop: bool | None = None  # None: no e-stop message received
        self.why: Stop | None = None if armed else Stop(StopReason.DISARMED)

    def arm(self) -> str | None:
        """Arm; returns why it is refused, or None when armed."""
        if self.estop:
            return "refused: the emergency stop is pressed (release it, then arm)"
        if self.why is not None and self.why.reason is StopReason.SHUTDOWN:
            return "refused: shutting down"
        self.armed, self.why = True, None
        return None

    def disarm(self, stop: Stop) -> None:
        self.armed, self.why = False, stop

    def set_estop(self, pressed: bool) -> Stop | None:
        """Record the e-stop's state; returns the stop to command when it has just been pressed."""
        was, self.estop = self.estop, pressed
        if pressed:
            if was and not self.armed:
                return None  # held: the stop was commanded when it was pressed
            stop = Stop(StopReason.ESTOP)
            self.disarm(stop)
            return stop
        if was and self.why is not None and self.why.reason is StopReason.ESTOP:
            self.why = Stop(StopReason.DISARMED, "emergency stop released: arm again (~/enable)")
        return None
