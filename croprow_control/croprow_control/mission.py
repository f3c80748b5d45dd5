"""Whole-field mission: follow a row, stop at its end, turn in the headland into the next row; no ROS.

States (``State``) and what drives them::

    FOLLOW ──end seen and within approach_distance_m──▶ END_APPROACH ──base at the end──▶ AT_END
       ▲                                                                                 │
       │                          stop / all rows driven ◀───────────────────────────────┤
       │                                   ▼                                             ▼
       └──enter_distance_m on the new row── ENTER ◀── TURN (out, pivot, cross, pivot) ◀────┘
                                                                       DONE (zero velocity)

* FOLLOW steers by the line (the law of ``law.py``) and keeps the end of the row that perception
  reports (``CropRowLine.row_end_m``) as a point in the odometry frame, the median of the last few.
* END_APPROACH: the last ≈ 2 m of row leave the camera's view (it starts ≈ 1.2 m ahead of the base),
  so the robot drives them on odometry along the row it saw last, slowing to stop ``end_offset_m`` m
  past the last plant; estimates of the end still refine it, but only within ``END_GATE`` of it, and
  a line whose curve reaches ``PAST_END`` beyond the end (the headland's, a neighbour's) is not steered by.
* TURN: out of the row by ``turn_out_m`` m, pivot 90°, cross one row spacing (the parameter, or the
  spacing perception measured), pivot 90° again: a footprint that keeps the body out of the crop and
  inside the headland.
* ENTER: follow the new row; after ``enter_distance_m`` m it is FOLLOW again.

Safety (every state): disarm, a stale or implausible line → zero velocity (the node's SafetyMonitor).
A lost row stops the robot where the row must be seen (FOLLOW, ENTER once the row was found); stale
odometry stops it where odometry is needed (END_APPROACH, TURN, ENTER). Without any odometry the
robot follows the row and stops when the end comes within ``approach_distance_m`` (it cannot cross the
blind zone). Signs: REP-103 (x forward, y left, yaw counter-clockwise), as ``croprow_msgs_py/line.py``.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import Enum
from typing import ClassVar

from croprow_msgs_py.config import setting
from croprow_msgs_py.line import CropRowLine

from .law import RowController, Stop, StopReason, curve_law

AT_ROW_END = ("stop", "turn_left", "turn_right", "serpentine")
HALF_BODY = 0.6  # m: half the Husky's diagonal, what it sweeps turning in place (0.99 × 0.67 m)
TRACK = 150  # frames (≈ 2 m at 0.4 m/s and 30 Hz) of the robot's path along the row that steer the blind
# zone: over 1 m the path of a robot still settling onto a 0.04 1/m row turned at 0.016 1/m (5 cm, 3° off)
CURVATURE_MIN_SPAN = 1.5  # m of row a fit must span for its curvature to count
END_SAMPLES = 5  # row-end estimates whose median is the end (the nearest ones are the most accurate)
# m: in END_APPROACH the end is the point seen when the approach began; an estimate this far from it is
# not that end. As the end enters the camera's blind zone (≈ 1.2 m), low-confidence frames can report
# a row end 2 m ahead (headland weeds, the remembered row): six such frames in a row once outvoted the
# median and the robot stopped 1.35 m past the last plant (straight field, seed 1). Gated
# against the moving median instead, estimates just inside the gate dragged it along (a unit test)
END_GATE = 0.3
# m: in END_APPROACH a curve fitted to ground this far past the row's end is not the row. Once the end
# nears the camera's blind zone the row is out of view, but the frames still find lines — headland
# weeds, a neighbouring row seen at an angle — with curves reaching 1.5–1.9 m past the end and headings of
# 7–27°; steering by them turned the base 10° towards the next row 1 m before the end, and it then
# entered the row beyond it (the short-field turn test, field seed 4). The row's own curves end 0.15 m past
# it (its last plant and the row end's own scatter)
PAST_END = 0.5


class State(Enum):
    FOLLOW = "follow"
    END_APPROACH = "end_approach"
    AT_END = "at_end"
    TURN = "turn"
    ENTER = "enter"
    DONE = "done"


@dataclass(frozen=True)
class MissionParams:
    """What the robot does at a row's end (node parameters ``mission.*``)."""

    # earlier names of fields: a value given by one is refused, naming the field's name now
    RENAMED: ClassVar[dict[str, str]] = {"row_spacing": "row_spacing_m", "headland_width": "headland_width_m",
                                         "end_offset": "end_offset_m", "approach_distance": "approach_distance_m",
                                         "turn_out": "turn_out_m", "headland_speed": "headland_speed_mps",
                                         "turn_rate": "turn_rate_radps", "enter_distance": "enter_distance_m",
                                         "acquire_distance": "acquire_distance_m", "odom_timeout": "odom_timeout_s"}
    at_row_end: str = setting("stop", "stop (default, safe) | turn_left / turn_right (into the neighbouring row "
                                      "on that side, then stop at its end) | serpentine (alternate, rows times)")
    rows: int = setting(0, "serpentine: rows to drive, the first one included (0 = until stopped)", 0, 10000)
    first_turn: str = setting("left", "serpentine: the side of the first turn (left | right)")
    row_spacing_m: float = setting(0.0, "m between row centre lines; 0 = the spacing perception measures", 0.0, 5.0)
    headland_width_m: float = setting(3.0, "m of headland beyond the row end; the turn must fit inside", 0.5, 50.0)
    end_offset_m: float = setting(0.15, "m past the last plant where the base stops (negative: short of it)",
                                -2.0, 2.0)
    min_end_confidence: float = setting(0.5, "row-end estimates below this confidence are not used", 0.0, 1.0)
    approach_distance_m: float = setting(2.5, "m before the end where odometry takes over from the camera",
                                       0.5, 20.0)
    turn_out_m: float = setting(0.9, "m the base drives past the row end before it turns", 0.0, 20.0)
    headland_speed_mps: float = setting(0.3, "m/s on the straight legs of the turn", 0.05, 2.0)
    turn_rate_radps: float = setting(0.6, "rad/s of the pivots", 0.05, 3.0)
    enter_distance_m: float = setting(1.5, "m on the new row before it counts as entered (FOLLOW again)", 0.0, 20.0)
    acquire_distance_m: float = setting(1.0, "m the robot creeps into the new row looking for it before it stops",
                                      0.1, 10.0)
    odom_timeout_s: float = setting(0.5, "s after which odometry is stale", 0.01, 10.0)

    def __post_init__(self) -> None:
        bad = []
        if self.at_row_end not in AT_ROW_END:
            bad.append(f"at_row_end must be one of {', '.join(AT_ROW_END)} (got {self.at_row_end!r})")
        if self.first_turn not in ("left", "right"):
            bad.append(f"first_turn must be left or right (got {self.first_turn!r})")
        reach = self.end_offset_m + self.turn_out_m + HALF_BODY
        if self.at_row_end != "stop" and reach > self.headland_width_m:
            bad.append(f"the turn reaches {reach:.2f} m into the headland (end_offset_m + turn_out_m + {HALF_BODY} m "
                       f"of body) but headland_width_m is {self.headland_width_m} m")
        if bad:
            raise ValueError("; ".join(bad))


@dataclass(frozen=True)
class Pose:
    """Odometry pose (odom frame) and its time (s, the line's clock)."""

    x: float
    y: float
    yaw: float
    stamp: float

    def to_local(self, px: float, py: float) -> tuple[float, float]:
        """An odom point in this pose's base_link."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = px - self.x, py - self.y
        return c * dx + s * dy, -s * dx + c * dy

    def to_odom(self, bx: float, by: float) -> tuple[float, float]:
        """A base_link point of this pose in odom."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return self.x + c * bx - s * by, self.y + s * bx + c * by


def wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


@dataclass(frozen=True)
class RowRef:
    """The row as last seen: its errors (offset m, heading rad, curvature 1/m) at ``pose``."""

    pose: Pose
    offset: float
    heading: float
    curvature: float

    def errors_at(self, pose: Pose) -> tuple[float, float, float]:
        """The same row's errors at a later ``pose`` (dead reckoning: the row stays where it was seen)."""
        # the row's point nearest the old robot centre, and its tangent, in odom; then in the new base_link
        c, s = math.cos(self.pose.yaw + self.heading), math.sin(self.pose.yaw + self.heading)
        nx, ny = -s, c  # the row's left normal
        px, py = self.pose.to_odom(0.0, 0.0)
        px, py = px + self.offset * nx * 1.0, py + self.offset * ny * 1.0
        # walk along the arc to the point abreast of the new pose (constant curvature)
        along = (pose.x - px) * c + (pose.y - py) * s
        turn = self.curvature * along
        if abs(self.curvature) > 1e-9:
            r = 1.0 / self.curvature
            qx = px + r * (math.sin(self.pose.yaw + self.heading + turn) - s)
            qy = py - r * (math.cos(self.pose.yaw + self.heading + turn) - c)
        else:
            qx, qy = px + along * c, py + along * s
        tangent = self.pose.yaw + self.heading + turn
        bx, by = pose.to_local(qx, qy)
        heading = wrap(tangent - pose.yaw)
        return by * math.cos(heading) - bx * math.sin(heading), heading, self.curvature


def _median(values: list[float]) -> float:
    xs = sorted(values)
    n = len(xs)
    return 0.5 * (xs[(n - 1) // 2] + xs[n // 2])


def path_ref(track: list[tuple[Pose, float, float, float]]) -> RowRef:
    """The row ahead from the robot's path while it followed the row: [(pose, row offset, row heading,
    curvature or NaN), …], oldest first.

    Following closes the loop on many frames, so the path is a filtered copy of the row: its direction
    beats any one fit (those just before the end leaves the view were off by up to 3° and 6 cm, 11 cm
    after 2.5 m blind when the last good fit was extrapolated). The row is the path, fitted as
    y = a + b·x + κ·x²/2 in the newest pose's frame, shifted by the median offset the camera saw. κ is
    the path's own turning per metre over the whole track (≈ 2 m): the fits' curvature is pulled
    towards straight by their prior (0.005 for 0.04 1/m rows; the median of the fits' where the path is
    short).
    """
    last = track[-1][0]
    curvatures = [k for *_, k in track if math.isfinite(k)]
    kappa = _median(curvatures) if curvatures else 0.0
    length = sum(math.hypot(b.x - a.x, b.y - a.y) for (a, *_), (b, *_) in zip(track, track[1:]))
    if length >= 1.0:  # the path's own turning per metre: the robot has been turning with the row
        kappa = wrap(last.yaw - track[0][0].yaw) / length
    offset = _median([o for _, o, _, _ in track])
    pts = [last.to_local(p.x, p.y) for p, *_ in track]
    xs = [x for x, _ in pts]
    ys = [y - 0.5 * kappa * x * x for x, y in pts]
    n, sx, sy = len(xs), sum(xs), sum(ys)
    det = n * sum(x * x for x in xs) - sx * sx
    if n < 10 or max(xs) - min(xs) < 0.3 or det <= 1e-12:  # too short a path: the newest fit alone
        _, off, heading, _ = track[-1]
        return RowRef(last, off, heading, kappa)
    b = (n * sum(x * y for x, y in zip(xs, ys)) - sx * sy) / det
    a = (sy - b * sx) / n
    heading = math.atan(b)
    return RowRef(last, a * math.cos(heading) + offset, heading, kappa)


@dataclass(frozen=True)
class Command:
    """What to do now: velocity (v m/s, ω rad/s), or a stop with its reason."""

    v: float
    w: float
    stop: Stop | None = None


class Mission:
    """The state machine. ``step`` is called for each line with the node's odometry pose (or None)."""

    def __init__(self, params: MissionParams = MissionParams(), law: RowController | None = None) -> None:
        self.p = params
        self.law = law or RowController()
        self.rows_done = 0
        self.reset()

    def reset(self) -> None:
        """Back to FOLLOW on the row under the robot (arming starts a new mission)."""
        self.state = State.FOLLOW
        self.reason = "following the row"
        self.history: deque[State] = deque([State.FOLLOW], maxlen=100)  # the states passed through, in order
        self.rows_done = 0
        self.turns = 0
        self._ends: deque[tuple[float, float]] = deque(maxlen=END_SAMPLES)
        self._approach_end: tuple[float, float] | None = None  # the end as END_APPROACH began (END_GATE)
        self._ref: RowRef | None = None
        self._track: deque[tuple[Pose, float, float, float]] = deque(maxlen=TRACK)
        self._spacing: deque[float] = deque(maxlen=30)
        self._turn: list | None = None
        self._leg_start: Pose | None = None
        self._row_start: Pose | None = None
        self._found_new_row = False
        self.law.reset()

    # --- what the node and diagnostics read ------------------------------------------------
    @property
    def expects_row(self) -> bool:
        """Whether a lost row is a fault now (the camera must see the row in this state)."""
        if self.state is State.FOLLOW:
            return True
        return self.state is State.ENTER and self._found_new_row

    @property
    def needs_odometry(self) -> bool:
        return self.state in (State.END_APPROACH, State.TURN, State.ENTER) or (
            self.p.at_row_end != "stop" and self.state is State.AT_END)

    @property
    def row_end(self) -> tuple[float, float] | None:
        """The end of the current row in odom (median of the recent estimates), if seen."""
        if not self._ends:
            return None
        xs = sorted(e[0] for e in self._ends)
        ys = sorted(e[1] for e in self._ends)
        return xs[len(xs) // 2], ys[len(ys) // 2]

    def to_end(self, pose: Pose | None) -> float | None:
        """Metres from the base to the stopping point (row end + end_offset_m) along its heading."""
        end = self.row_end
        if end is None or pose is None:
            return None
        return pose.to_local(*end)[0] + self.p.end_offset_m

    def spacing(self) -> float | None:
        if self.p.row_spacing_m > 0:
            return self.p.row_spacing_m
        if not self._spacing:
            return None
        xs = sorted(self._spacing)
        return xs[len(xs) // 2]

    def along_row(self, pose: Pose | None) -> float | None:
        """Metres driven since this row was entered (odometry)."""
        if pose is None or self._row_start is None:
            return None
        return math.hypot(pose.x - self._row_start.x, pose.y - self._row_start.y)

    # --- the machine ----------------------------------------------------------------------
    def _go(self, state: State, reason: str) -> None:
        self.state, self.reason = state, reason
        self.history.append(state)
        if state is State.END_APPROACH:
            self._approach_end = self.row_end

    def step(self, now: float, line: CropRowLine, usable: bool, pose: Pose | None, dt: float) -> Command:
        """The command for this line; ``usable``: the law can steer by it (and safety agrees)."""
        if pose is not None and now - pose.stamp > self.p.odom_timeout_s:
            pose = None
        if self.needs_odometry and pose is None:
            return Command(0.0, 0.0, Stop(StopReason.ODOM_LOST, f"needed in {self.state.value}"))
        if self._row_start is None and pose is not None:
            self._row_start = pose
        if usable and self.state is State.END_APPROACH and self._past_end(line, pose):
            usable = False  # driven like a lost frame: by the row seen last
        if usable:
            self._remember(line, pose)
        handler = {State.FOLLOW: self._follow, State.END_APPROACH: self._approach, State.AT_END: self._at_end,
                   State.TURN: self._turning, State.ENTER: self._enter, State.DONE: self._done}[self.state]
        return handler(line, usable, pose, dt)

    def _remember(self, line: CropRowLine, pose: Pose | None) -> None:
        if not line.has_curve:
            return
        if math.isfinite(line.row_spacing_m):
            self._spacing.append(line.row_spacing_m)
        if pose is None:
            return
        span = line.curve_far_m - line.curve_near_m
        self._track.append((pose, line.row_offset_m, line.row_heading_rad,
                            line.row_curvature if span >= CURVATURE_MIN_SPAN else math.nan))
        self._ref = None  # made again from the track when the camera loses the row
        if self.state in (State.FOLLOW, State.ENTER, State.END_APPROACH) and line.has_row_end \
                and line.row_end_confidence >= self.p.min_end_confidence:
            d = line.row_end_m
            lateral = line.row_offset_m + math.tan(line.row_heading_rad) * d + 0.5 * line.row_curvature * d * d
            end = pose.to_odom(d, lateral)
            seen = self._approach_end
            if self.state is State.END_APPROACH and seen is not None \
                    and math.hypot(end[0] - seen[0], end[1] - seen[1]) > END_GATE:
                return
            self._ends.append(end)

    def _past_end(self, line: CropRowLine, pose: Pose | None) -> bool:
        """The line's curve reaches more than ``PAST_END`` beyond the row's end: it is fitted to something
        else than the row (whose plants stop there)."""
        left = self.to_end(pose)
        return left is not None and line.has_curve and line.curve_far_m > left - self.p.end_offset_m + PAST_END

    def _blind_ref(self) -> RowRef | None:
        """The row for the blind zone, from the robot's own recent path along it (``path_ref``)."""
        if self._ref is None and self._track:
            self._ref = path_ref(list(self._track))
        return self._ref

    def _follow(self, line, usable, pose, dt) -> Command:
        if pose is None and usable and line.has_row_end and line.row_end_confidence >= self.p.min_end_confidence \
                and line.row_end_m + self.p.end_offset_m <= self.p.approach_distance_m:
            # no odometry: the blind zone cannot be crossed, so stop where the end comes near
            self._go(State.DONE, "row end ahead; no odometry to drive the last metres")
            return self._done(line, usable, pose, dt)
        left = self.to_end(pose)
        if left is not None and left <= self.p.approach_distance_m:
            self._go(State.END_APPROACH, f"row end {left:.2f} m ahead")
            return self._approach(line, usable, pose, dt)
        if not usable:  # a bad frame: repeat the last command until the safety monitor says lost
            return Command(self.law.v, self.law.w)
        return Command(*self.law.follow(line, dt))

    def _steer_by_row(self, line, usable, pose, dt, v: float) -> tuple[float, float]:
        """ω along the row: from the line while the camera sees it, else from the row seen last."""
        if usable:
            errors = (line.row_offset_m, line.row_heading_rad, line.row_curvature) if line.has_curve else None
        else:
            ref = self._blind_ref()
            errors = ref.errors_at(pose) if ref is not None else None
        if errors is None:  # paper law, image line only
            return self.law.follow(line, dt)
        w = curve_law(max(self.law.v, 0.0), *errors, self.law.p)
        return self.law.limited(v, w, dt)

    def _approach(self, line, usable, pose, dt) -> Command:
        left = self.to_end(pose)
        if left is None or not (usable or self._blind_ref() is not None):  # nothing to steer the blind zone by
            return Command(0.0, 0.0, Stop(StopReason.LOST, "row end ahead but no row seen to drive it by"))
        if left <= 0.005 or (left <= 0.03 and self.law.v <= 0.05):
            self.law.limited(0.0, 0.0, 1e9)
            self._go(State.AT_END, f"at the row end ({left:+.2f} m)")
            return self._at_end(line, usable, pose, dt)
        # v² = 2·a·s: arrive with zero speed at the stopping point, within the acceleration limit
        v = min(self.law.p.linear_speed_mps, math.sqrt(2 * self.law.p.max_linear_accel_mps2 * 0.8 * max(left, 0.0)))
        return Command(*self._steer_by_row(line, usable, pose, dt, max(v, 0.05)))

    def _at_end(self, line, usable, pose, dt) -> Command:
        self.rows_done += 1
        mode = self.p.at_row_end
        if mode == "stop" or (mode in ("turn_left", "turn_right") and self.turns >= 1) \
                or (mode == "serpentine" and self.p.rows and self.rows_done >= self.p.rows):
            self._go(State.DONE, f"{self.rows_done} row(s) driven; stopped at the row end")
            return self._done(line, usable, pose, dt)
        spacing = self.spacing()
        if spacing is None:
            self._go(State.DONE, "row spacing unknown (set mission.row_spacing_m): stopped at the row end")
            return self._done(line, usable, pose, dt)
        if mode == "serpentine":
            first = 1 if self.p.first_turn == "left" else -1
            side = first if self.turns % 2 == 0 else -first
        else:
            side = 1 if mode == "turn_left" else -1
        ref = self._blind_ref()
        row_dir = pose.yaw + (ref.errors_at(pose)[1] if ref is not None else 0.0)
        self._turn = self._plan(pose, row_dir, side, spacing)
        self.turns += 1
        self._leg_start = pose
        self._go(State.TURN, f"turning {'left' if side > 0 else 'right'} into the next row "
                             f"({spacing:.2f} m over)")
        return Command(0.0, 0.0)

    def _plan(self, pose: Pose, row_dir: float, side: int, spacing: float) -> list:
        """Legs of the headland turn: ('drive', heading, distance) and ('pivot', heading)."""
        cross = row_dir + side * math.pi / 2
        return [("drive", row_dir, self.p.turn_out_m), ("pivot", cross), ("drive", cross, spacing),
                ("pivot", row_dir + math.pi)]

    def _turning(self, line, usable, pose, dt) -> Command:
        leg = self._turn[0]
        if leg[0] == "pivot":
            err = wrap(leg[1] - pose.yaw)
            if abs(err) < math.radians(1.0):
                return self._next_leg(pose, dt)
            w = max(-self.p.turn_rate_radps, min(self.p.turn_rate_radps, 2.5 * err))
            return Command(*self.law.limited(0.0, w, dt))
        _, heading, distance = leg
        start = self._leg_start
        c, s = math.cos(heading), math.sin(heading)
        along = (pose.x - start.x) * c + (pose.y - start.y) * s
        left = distance - along
        if left <= 0.005:
            return self._next_leg(pose, dt)
        aside = -(pose.x - start.x) * s + (pose.y - start.y) * c  # left of the leg's line
        v = min(self.p.headland_speed_mps, math.sqrt(2 * self.law.p.max_linear_accel_mps2 * 0.8 * left))
        w = 3.0 * wrap(heading - pose.yaw) - 3.0 * aside
        return Command(*self.law.limited(max(v, 0.05), w, dt))

    def _next_leg(self, pose: Pose, dt: float) -> Command:
        self._turn.pop(0)
        self.law.limited(0.0, 0.0, 1e9)  # each leg starts from rest
        self._leg_start = pose
        if not self._turn:
            self._ends.clear()
            self._ref = None
            self._track.clear()
            self._found_new_row = False
            self._row_start = pose
            self._go(State.ENTER, "entering the next row")
            self.law.reset()
        return Command(0.0, 0.0)

    def _enter(self, line, usable, pose, dt) -> Command:
        driven = self.along_row(pose) or 0.0
        if usable:
            if not self._found_new_row:
                self._found_new_row = True
                self.reason = "following the new row"
            if driven >= self.p.enter_distance_m:
                self._go(State.FOLLOW, "following the row")
            return Command(*self.law.follow(line, dt))
        if self._found_new_row:  # as in FOLLOW: the safety monitor stops it after max_bad_frames
            return Command(self.law.v, self.law.w)
        if driven >= self.p.acquire_distance_m:
            return Command(0.0, 0.0, Stop(StopReason.LOST, f"no row after {driven:.2f} m into the next row"))
        return Command(*self._creep(pose, dt))

    def _creep(self, pose: Pose, dt: float) -> tuple[float, float]:
        """Straight on, slowly, in the direction the turn ended (looking for the new row)."""
        heading = self._row_start.yaw
        return self.law.limited(0.5 * self.p.headland_speed_mps, 2.0 * wrap(heading - pose.yaw), dt)

    def _done(self, line, usable, pose, dt) -> Command:
        self.law.limited(0.0, 0.0, 1e9)
        return Command(0.0, 0.0, Stop(StopReason.ROW_END, self.reason))
