"""The FollowRow action's decisions (croprow_interfaces/action/FollowRow): whether a goal can start, its
feedback and, once, its outcome, from the mission and the controller's stops; no ROS.

A goal arms the controller and drives the mission with the goal's rows and row-end behaviour. It ends
DONE when the mission stopped at the last row's end, CANCELED when cancelled, and with the stop's code
when the controller stopped the robot for a lost, stale or implausible line, stale odometry, the e-stop
or a disarm (``~/enable`` false, deactivate, shutdown). The node (``node.py``) carries these to and from
rclpy's action server and disarms the controller when a goal ends.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import IntEnum

from croprow_msgs_py.line import CropRowLine

from .law import Stop, StopReason
from .mission import AT_ROW_END, MissionParams, State

MAX_ROWS = 10000  # as mission.rows
# rows of the modes that drive a fixed number: stop at this row's end; turn once, stop at the next one's
FIXED_ROWS = {"stop": 1, "turn_left": 2, "turn_right": 2}
FIRST_LINE_TIMEOUT_S = 5.0  # s (controller clock) a goal waits for its first line before it aborts as STALE
ODOM_JUMP_M = 0.5  # m between two odometry samples: a reset of odometry, not driven distance


class Code(IntEnum):
    """FollowRow result codes (CODE_* of the action)."""

    DONE = 0
    CANCELED = 1
    LOST = 2
    STALE = 3
    IMPLAUSIBLE = 4
    ODOM_LOST = 5
    ESTOP = 6
    DISARMED = 7
    REJECTED = 8


# the stops that end a goal. NO_LINE does not (the first line is awaited, FIRST_LINE_TIMEOUT_S); ROW_END
# ends it through the mission's DONE state
STOP_CODES = {StopReason.LOST: Code.LOST, StopReason.STALE: Code.STALE, StopReason.IMPLAUSIBLE: Code.IMPLAUSIBLE,
              StopReason.ODOM_LOST: Code.ODOM_LOST, StopReason.ESTOP: Code.ESTOP, StopReason.DISARMED: Code.DISARMED,
              StopReason.LATCHED: Code.DISARMED, StopReason.SHUTDOWN: Code.DISARMED}


class GoalRefused(ValueError):
    """A goal that cannot start; the message says why (the result's reason)."""


def mission_for_goal(base: MissionParams, rows: int, at_row_end: str = "", first_turn: str = "") -> MissionParams:
    """The mission parameters a goal drives: ``base`` (the node's ``mission.*``) with the goal's values
    ("" keeps the parameter's). GoalRefused says what is wrong with them."""
    mode = at_row_end or base.at_row_end
    if mode not in AT_ROW_END:
        raise GoalRefused(f"at_row_end must be one of {', '.join(AT_ROW_END)} or '' for mission.at_row_end "
                          f"(got {at_row_end!r})")
    side = first_turn or base.first_turn
    if side not in ("left", "right"):
        raise GoalRefused(f"first_turn must be left, right or '' for mission.first_turn (got {first_turn!r})")
    if not 0 <= rows <= MAX_ROWS:
        raise GoalRefused(f"rows must be within 0..{MAX_ROWS} (got {rows})")
    fixed = FIXED_ROWS.get(mode)
    if fixed is not None and rows != fixed:
        raise GoalRefused(f"at_row_end {mode!r} drives {fixed} row(s): rows must be {fixed} (got {rows}); "
                          f"serpentine drives any number")
    try:
        return replace(base, at_row_end=mode, first_turn=side, rows=rows if mode == "serpentine" else base.rows)
    except ValueError as exc:  # the parameters' own checks (a turn that does not fit the headland)
        raise GoalRefused(str(exc)) from None


@dataclass(frozen=True)
class Outcome:
    """How a goal ended: the action's result."""

    code: Code
    reason: str
    rows_completed: int
    distance_m: float


@dataclass(frozen=True)
class Feedback:
    """The action's feedback; NaN where a value is not known."""

    state: str
    row_index: int
    distance_m: float
    lateral_error_m: float
    heading_error_rad: float
    to_row_end_m: float


def refused(reason: str) -> Outcome:
    return Outcome(Code.REJECTED, f"refused: {reason}", 0, 0.0)


class GoalRun:
    """One accepted goal, from arming to its outcome (set once: ``outcome``)."""

    def __init__(self, rows: int, params: MissionParams, started: float,
                 first_line_timeout_s: float = FIRST_LINE_TIMEOUT_S) -> None:
        self.rows = rows
        self.params = params  # the mission's parameters under this goal
        self.started = started
        self.first_line_timeout_s = first_line_timeout_s
        self.distance_m = 0.0
        self.outcome: Outcome | None = None
        self._xy: tuple[float, float] | None = None

    @property
    def active(self) -> bool:
        return self.outcome is None

    def over(self, base: MissionParams) -> MissionParams:
        """The goal's mission parameters on top of new ``mission.*`` values (a parameter set during a goal)."""
        try:
            return mission_for_goal(base, self.rows, self.params.at_row_end, self.params.first_turn)
        except GoalRefused:
            return self.params

    def odometry(self, x: float, y: float) -> None:
        """An odometry position (m): the distance driven under this goal."""
        if self._xy is not None:
            step = math.hypot(x - self._xy[0], y - self._xy[1])
            if step <= ODOM_JUMP_M:
                self.distance_m += step
        self._xy = (x, y)

    def _end(self, code: Code, reason: str, rows_done: int) -> Outcome:
        if self.outcome is None:
            self.outcome = Outcome(code, reason, rows_done, self.distance_m)
        return self.outcome

    def _mission_done(self, rows_done: int, reason: str, odom_fresh: bool) -> Outcome:
        if self.rows and rows_done >= self.rows:
            return self._end(Code.DONE, f"{rows_done} row(s) driven; stopped at the row end", rows_done)
        # the mission stopped short: no odometry for the last metres, or no row spacing to turn by
        code = Code.LOST if odom_fresh else Code.ODOM_LOST
        return self._end(code, f"stopped after {rows_done} of {self.rows or 'unlimited'} row(s): {reason}", rows_done)

    def stopped(self, stop: Stop, state: State, rows_done: int, reason: str, odom_fresh: bool) -> Outcome | None:
        """The controller commanded zero for ``stop`` (mission ``state``, its ``reason``): the outcome when
        this ends the goal, else None."""
        if self.outcome is not None:
            return self.outcome
        if stop.reason is StopReason.ROW_END:
            return self._mission_done(rows_done, reason, odom_fresh) if state is State.DONE else None
        code = STOP_CODES.get(stop.reason)
        return None if code is None else self._end(code, str(stop), rows_done)

    def tick(self, now: float, stop: Stop | None, state: State, rows_done: int, reason: str,
             odom_fresh: bool) -> Outcome | None:
        """Called a few times a second: the outcome once the goal has ended (also a mission that reached
        DONE without a new stop, and a first line that never came)."""
        if self.outcome is not None:
            return self.outcome
        if state is State.DONE:
            return self._mission_done(rows_done, reason, odom_fresh)
        if stop is not None and stop.reason is StopReason.NO_LINE and now - self.started > self.first_line_timeout_s:
            return self._end(Code.STALE, f"no crop-row line within {self.first_line_timeout_s:g} s of the goal "
                                         f"(camera or perception down)", rows_done)
        return None

    def cancel(self, rows_done: int) -> Outcome:
        return self._end(Code.CANCELED, "canceled: zero command", rows_done)

    def feedback(self, state: State, rows_done: int, line: CropRowLine | None, to_row_end_m: float | None) -> Feedback:
        """``line``: the newest line, None when there is none or it is stale."""
        curve = line is not None and line.has_curve
        return Feedback(state.name, rows_done, self.distance_m,
                        line.row_offset_m if curve else math.nan, line.row_heading_rad if curve else math.nan,
                        math.nan if to_row_end_m is None else to_row_end_m)
