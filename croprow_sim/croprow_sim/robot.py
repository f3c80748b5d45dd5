"""Husky-like differential-drive robot: kinematics with acceleration limits, ground disturbances."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from croprow_msgs_py.config import setting


@dataclass(frozen=True)
class RobotParams:
    length: float = setting(0.99, "m (Husky A200: 0.99)")
    width: float = setting(0.67, "m (Husky A200: 0.67)")
    track: float = setting(0.555, "m between wheel centres")
    max_linear: float = setting(1.0, "m/s")
    max_angular: float = setting(2.0, "rad/s")
    max_linear_accel: float = setting(1.0, "m/s²")
    max_angular_accel: float = setting(2.0, "rad/s²")


@dataclass
class RobotState:
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    v: float = 0.0
    w: float = 0.0


def _toward(cur: float, target: float, step: float) -> float:
    return cur + max(-step, min(step, target - cur))


class DiffDrive:
    """Unicycle kinematics of a skid/diff-drive base; commands are rate- and speed-limited."""

    def __init__(self, params: RobotParams = RobotParams(), state: RobotState | None = None) -> None:
        self.p = params
        self.state = state or RobotState()
        self.cmd = (0.0, 0.0)

    def command(self, v: float, w: float) -> bool:
        """Set the target velocity; NaN/inf commands are refused (returns False)."""
        if not (math.isfinite(v) and math.isfinite(w)):
            return False
        self.cmd = (max(-self.p.max_linear, min(self.p.max_linear, v)),
                    max(-self.p.max_angular, min(self.p.max_angular, w)))
        return True

    def step(self, dt: float) -> RobotState:
        s, p = self.state, self.p
        s.v = _toward(s.v, self.cmd[0], p.max_linear_accel * dt)
        s.w = _toward(s.w, self.cmd[1], p.max_angular_accel * dt)
        if abs(s.w) > 1e-9:  # exact arc integration
            s.x += s.v / s.w * (math.sin(s.yaw + s.w * dt) - math.sin(s.yaw))
            s.y -= s.v / s.w * (math.cos(s.yaw + s.w * dt) - math.cos(s.yaw))
        else:
            s.x += s.v * dt * math.cos(s.yaw)
            s.y += s.v * dt * math.sin(s.yaw)
        s.yaw = math.atan2(math.sin(s.yaw + s.w * dt), math.cos(s.yaw + s.w * dt))
        return s


class GroundDisturbance:
    """Smooth pseudo-random body pitch/roll (rad) as a function of distance travelled."""

    def __init__(self, amplitude_deg: float, seed: int = 0) -> None:
        rng = np.random.default_rng(seed + 4242)
        self.amp = math.radians(amplitude_deg)
        self.freqs = rng.uniform(0.5, 3.0, (2, 4))  # cycles per metre
        self.phases = rng.uniform(0, 2 * math.pi, (2, 4))

    def __call__(self, distance: float) -> tuple[float, float]:
        if self.amp == 0:
            return 0.0, 0.0
        waves = np.sin(2 * math.pi * self.freqs * distance + self.phases).mean(axis=1)
        return float(self.amp * waves[0] * 1.6), float(self.amp * waves[1] * 1.6)
