"""What the controller does with each crop-row line: the safety monitor's verdict, then the mission's
command (and its law's), with the time since the last command; no ROS.

The controller node runs one ``LineFollower`` on its line topic (and adds arming, the e-stop, the
watchdog and the publishing); ``croprow_bringup.fastloop`` runs the same in one process.
"""
from __future__ import annotations

from croprow_msgs_py.line import CropRowLine

from .law import ControlParams, RowController, SafetyMonitor, SafetyParams, Stop, usable
from .mission import Command, Mission, MissionParams, Pose

MAX_DT = 0.5  # s: a longer wait between commands is stepped as this (the law's rate limits and integral)


class LineFollower:
    """The law, the safety monitor and the mission, stepped once per line."""

    def __init__(self, control: ControlParams = ControlParams(), safety: SafetyParams = SafetyParams(),
                 mission: MissionParams = MissionParams()) -> None:
        self.law = RowController(control)
        self.safety = SafetyMonitor(safety)
        self.mission = Mission(mission, self.law)
        self._last_cmd_time: float | None = None
        self.last_line: CropRowLine | None = None  # the newest line stepped (the FollowRow action's feedback)

    def rearm(self) -> None:
        """A new mission with a fresh safety monitor (what arming does)."""
        self.safety = SafetyMonitor(self.safety.p)
        self.mission.reset()
        self.last_line = None

    def halt(self) -> None:
        """The robot was stopped at once: the law starts afresh and the next command has no time step."""
        self.law.reset()
        self._last_cmd_time = None

    def safety_stop(self, now: float) -> Stop | None:
        """The safety monitor's reason to stop, less a lost row where the mission drives blind."""
        return self.safety.reason_to_stop(now, blind=not self.mission.expects_row)

    def _dt(self, now: float) -> float:
        dt = 0.0 if self._last_cmd_time is None else now - self._last_cmd_time
        self._last_cmd_time = now
        return min(max(dt, 0.0), MAX_DT)

    def step(self, now: float, line: CropRowLine, pose: Pose | None) -> tuple[Stop | None, Command | None]:
        """(a safety stop, None) or (None, the mission's command) for a line received at ``now``."""
        self.last_line = line
        good = self.safety.observe(now, line, usable(line, self.law.p))
        stop = self.safety_stop(now)
        if stop:
            return stop, None
        return None, self.mission.step(now, line, good, pose, self._dt(now))
