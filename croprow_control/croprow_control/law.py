"""Visual-servoing control law (de Silva et al. 2023, Eq. 5) and safety logic; no ROS.

    ω = α · (w1 · Δθ + w2 · ΔLx2)

with Δθ = atan((Lx2 − Lx1)/H) in radians (positive: the row's far end leans left, so turn left) and
ΔLx2 = ((W−1)/2 − Lx2)/W, the bottom point's offset from the image centre as a fraction of the width
(positive: the row is left of the robot, so turn left). ω follows REP-103 (positive = counter-clockwise).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class ControlParams:
    alpha: float = field(default=3.0, metadata={"doc": "proportional gain α (rad/s per unit error)"})
    w1: float = field(default=1.0, metadata={"doc": "weight of the angle error Δθ (rad)"})
    w2: float = field(default=2.5, metadata={"doc": "weight of the offset error ΔLx2 (fraction of width)"})
    linear_speed: float = field(default=0.4, metadata={"doc": "constant forward speed V* (m/s)"})
    ki: float = field(default=0.0, metadata={"doc": "integral gain on the combined error (0 = P only, as the paper)"})
    kd: float = field(default=0.0, metadata={"doc": "derivative gain on the combined error"})
    integral_limit: float = field(default=0.5, metadata={"doc": "anti wind-up bound of the integral term"})
    input_lowpass: float = field(default=0.0, metadata={
        "doc": "weight of the previous filtered input, 0 = no filter, 0.9 = heavy smoothing"})
    max_linear: float = field(default=1.0, metadata={"doc": "|v| limit (Husky A200: 1.0 m/s)"})
    max_angular: float = field(default=1.0, metadata={"doc": "|ω| limit (rad/s)"})
    max_linear_accel: float = field(default=1.0, metadata={"doc": "|dv/dt| limit (m/s²)"})
    max_angular_accel: float = field(default=1.0, metadata={"doc": "|dω/dt| limit (rad/s²)"})

    def __post_init__(self) -> None:
        bad = [n for n in ("max_linear", "max_angular", "max_linear_accel", "max_angular_accel")
               if not getattr(self, n) > 0]
        if not 0 <= self.input_lowpass < 1:
            bad.append("input_lowpass")
        if bad:
            raise ValueError(f"invalid control parameter(s): {', '.join(bad)}")


def row_errors(lx1: float, lx2: float, width: int, height: int) -> tuple[float, float]:
    """(Δθ rad, ΔLx2 fraction of width) with the signs of this module's docstring."""
    return math.atan((lx2 - lx1) / height), ((width - 1) / 2 - lx2) / width


def _clamp(x: float, lim: float) -> float:
    return max(-lim, min(lim, x))


def rate_limit(previous: float, target: float, max_rate: float, dt: float) -> float:
    """Move from ``previous`` towards ``target`` by at most max_rate·dt."""
    step = max_rate * max(dt, 0.0)
    return previous + _clamp(target - previous, step)


class RowController:
    """Stateful law: filtered inputs, P(ID) on e = w1·Δθ + w2·ΔLx2, speed and acceleration limits."""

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
        return p.linear_speed, p.alpha * e + p.ki * self._integral + p.kd * de

    def update(self, dtheta: float, dlx2: float, dt: float) -> tuple[float, float]:
        """(v, ω) to command now, within the speed and acceleration limits."""
        v_t, w_t = self.target(dtheta, dlx2, dt)
        return self._limited(v_t, w_t, dt)

    def stop(self, dt: float) -> tuple[float, float]:
        """Decelerate towards zero within the limits (used when the line is lost or stale)."""
        self._prev_error = None
        return self._limited(0.0, 0.0, dt)

    def _limited(self, v_t: float, w_t: float, dt: float) -> tuple[float, float]:
        p = self.p
        self.v = rate_limit(self.v, _clamp(v_t, p.max_linear), p.max_linear_accel, dt)
        self.w = rate_limit(self.w, _clamp(w_t, p.max_angular), p.max_angular_accel, dt)
        return self.v, self.w


@dataclass(frozen=True)
class SafetyParams:
    stale_timeout: float = field(default=0.5, metadata={"doc": "seconds without a line before stopping"})
    min_confidence: float = field(default=0.1, metadata={"doc": "lines below this confidence count as bad"})
    max_bad_frames: int = field(default=5, metadata={"doc": "consecutive lost/low-confidence lines before stopping"})


class SafetyMonitor:
    """Decides whether the robot may move; says why not."""

    def __init__(self, params: SafetyParams = SafetyParams()) -> None:
        self.p = params
        self.last_time: float | None = None
        self.bad_frames = 0

    def observe(self, now: float, found: bool, confidence: float, stamp: float = 0.0) -> bool:
        """Record a line; returns whether it is usable for control.

        Age is measured from the source image's ``stamp`` (same clock as ``now``) so that perception
        latency counts against the stale timeout; an unstamped line (0) counts from ``now``.
        """
        self.last_time = stamp if stamp > 0 else now
        good = found and confidence >= self.p.min_confidence and math.isfinite(confidence)
        self.bad_frames = 0 if good else self.bad_frames + 1
        return good

    def reason_to_stop(self, now: float) -> str | None:
        """None when moving is allowed, else a short human-readable reason."""
        if self.last_time is None:
            return "no crop-row line received yet"
        age = now - self.last_time
        if age > self.p.stale_timeout:
            return f"crop-row line is stale ({age:.2f} s old > {self.p.stale_timeout:.2f} s)"
        if self.bad_frames >= self.p.max_bad_frames:
            return f"crop row lost or low confidence ({self.bad_frames} frames)"
        return None
