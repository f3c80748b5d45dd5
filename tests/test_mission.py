"""The whole-field mission state machine (croprow_control/mission.py), without ROS.

A small kinematic world drives it: rows along ±x spaced SPACING apart, ending at x = 0 and x = END;
a fake camera reports the nearest row ahead (offset, heading, end when 2.3–6 m ahead) and loses
it in the last 2 m (the real camera's blind zone) and while the robot is turned across the rows.
"""
from __future__ import annotations

import math

import pytest

from croprow_control.law import ControlParams, RowController, StopReason
from croprow_control.mission import Mission, MissionParams, Pose, RowRef, State, path_ref
from croprow_msgs_py.line import CropRowLine

pytestmark = [pytest.mark.unit]

END = 5.0
SPACING = 0.6
DT = 1 / 30


def row_line(offset: float, heading: float, end: float = math.nan, conf: float = 0.9, spacing=SPACING,
             curvature: float = 0.0, far: float | None = None) -> CropRowLine:
    """A row seen from 1.2 m to ``far`` (default: 6 m, or 0.15 m past a row end in sight, as the sim's)."""
    far = far if far is not None else (min(6.0, end + 0.15) if math.isfinite(end) else 6.0)
    return CropRowLine(0, 0, "cam", 640, 360, True, 320.0, 320.0, 0.9, row_offset_m=offset, row_heading_rad=heading,
                       row_curvature=curvature, curve_confidence=conf, curve_near_m=1.2, curve_far_m=far,
                       row_end_m=end, row_end_confidence=0.9 if math.isfinite(end) else 0.0,
                       row_spacing_m=spacing)


NO_ROW = CropRowLine(0, 0, "cam", 640, 360, False)


class World:
    """Unicycle robot over a field of straight rows y = k·SPACING between x = 0 and x = END."""

    def __init__(self, x: float = 1.0, y: float = 0.0, yaw: float = 0.0, gap: tuple | None = None,
                 end: float = END) -> None:
        self.x, self.y, self.yaw, self.t, self.end = x, y, yaw, 0.0, end
        self.gap = gap  # (x0, x1): no plants there on any row
        self.v = self.w = 0.0

    def pose(self) -> Pose:
        return Pose(self.x, self.y, self.yaw, self.t)

    def camera(self) -> CropRowLine:
        forward = math.cos(self.yaw)
        if abs(forward) < math.cos(math.radians(25)):  # looking across the rows
            return NO_ROW
        direction = 1 if forward > 0 else -1
        row = round(self.y / SPACING) * SPACING
        to_end = (self.end - self.x) if direction > 0 else self.x
        if to_end < 2.0 or to_end > self.end + 1.5:  # the blind zone; or not yet facing a row head
            return NO_ROW
        if self.gap and self.gap[0] - 1.0 < self.x < self.gap[1] - 1.0:
            return NO_ROW  # the gap fills the near view
        heading = math.atan2(math.sin(-self.yaw if direction > 0 else math.pi - self.yaw),
                             math.cos(-self.yaw if direction > 0 else math.pi - self.yaw))
        offset = direction * (row - self.y) * math.cos(heading)
        end = to_end if to_end <= 6.0 else math.nan
        return row_line(offset, heading, end)

    def move(self, v: float, w: float) -> None:
        self.v, self.w = v, w
        self.x += v * math.cos(self.yaw) * DT
        self.y += v * math.sin(self.yaw) * DT
        self.yaw = math.atan2(math.sin(self.yaw + w * DT), math.cos(self.yaw + w * DT))
        self.t += DT


def drive(mission: Mission, world: World, frames: int = 4000, odometry=lambda k: True, camera=None):
    """Step until DONE or a stop; returns (states passed through in order, the last command)."""
    cmd = None
    for k in range(frames):
        line = camera(world) if camera else world.camera()
        usable = line.has_curve
        cmd = mission.step(world.t, line, usable, world.pose() if odometry(k) else None, DT)
        if cmd.stop is not None:
            break
        world.move(cmd.v, cmd.w)
    return list(mission.history), cmd


def mission(**kw) -> Mission:
    return Mission(MissionParams(**kw), RowController(ControlParams()))


def test_stop_mode_stops_the_base_just_past_the_last_plant():
    m, world = mission(), World()
    states, cmd = drive(m, world)
    assert states == [State.FOLLOW, State.END_APPROACH, State.AT_END, State.DONE]
    assert cmd.stop.reason is StopReason.ROW_END and (cmd.v, cmd.w) == (0.0, 0.0)
    assert world.x - END == pytest.approx(m.p.end_offset_m, abs=0.03)  # 0.15 m past, window −0.2…+0.5
    assert abs(world.y) < 0.01 and m.rows_done == 1


def test_a_negative_end_offset_stops_short_of_the_end():
    m, world = mission(end_offset_m=-0.3), World()
    drive(m, world)
    assert world.x - END == pytest.approx(-0.3, abs=0.03)


def test_serpentine_drives_three_rows_turning_left_then_right():
    m, world = mission(at_row_end="serpentine", rows=3), World(x=2.0)
    states, cmd = drive(m, world)
    assert states == [State.FOLLOW, State.END_APPROACH, State.AT_END, State.TURN, State.ENTER, State.FOLLOW,
                      State.END_APPROACH, State.AT_END, State.TURN, State.ENTER, State.FOLLOW, State.END_APPROACH,
                      State.AT_END, State.DONE]
    assert (m.rows_done, m.turns) == (3, 2)
    assert world.y == pytest.approx(2 * SPACING, abs=0.03) and abs(world.yaw) < math.radians(2)  # row 3, +x
    assert world.x - END == pytest.approx(m.p.end_offset_m, abs=0.03)
    assert cmd.stop.reason is StopReason.ROW_END


def test_serpentine_can_start_to_the_right_and_turn_left_once():
    m, world = mission(at_row_end="serpentine", rows=2, first_turn="right"), World(x=2.0)
    drive(m, world)
    assert world.y == pytest.approx(-SPACING, abs=0.03) and abs(abs(world.yaw) - math.pi) < math.radians(2)
    m, world = mission(at_row_end="turn_left"), World(x=2.0)
    drive(m, world)
    assert (m.rows_done, m.turns) == (2, 1) and world.y == pytest.approx(SPACING, abs=0.03)
    assert world.x == pytest.approx(-m.p.end_offset_m, abs=0.03)  # the second row ends at x = 0


def test_the_turn_stays_inside_the_headland():
    m, world = mission(at_row_end="turn_right"), World(x=2.0)
    reach = 0.0
    for _ in range(2000):
        cmd = m.step(world.t, world.camera(), world.camera().has_curve, world.pose(), DT)
        if cmd.stop:
            break
        world.move(cmd.v, cmd.w)
        reach = max(reach, world.x - END)
    assert reach == pytest.approx(m.p.end_offset_m + m.p.turn_out_m, abs=0.05)
    assert reach + 0.6 <= m.p.headland_width_m


def test_the_measured_spacing_is_used_when_none_is_set_and_a_set_one_wins():
    m = mission(at_row_end="turn_left")
    m.step(0.0, row_line(0.0, 0.0, spacing=0.72), True, Pose(0, 0, 0, 0), DT)
    assert m.spacing() == pytest.approx(0.72)
    assert mission(row_spacing_m=0.5).spacing() == 0.5


def test_no_spacing_known_stops_at_the_end_instead_of_guessing():
    world = World()
    m = mission(at_row_end="serpentine")
    states, cmd = drive(m, world, camera=lambda w: _without_spacing(w.camera()))
    assert states[-1] is State.DONE and "row spacing unknown" in m.reason
    assert cmd.stop.reason is StopReason.ROW_END


def _without_spacing(line: CropRowLine) -> CropRowLine:
    if not line.has_curve:
        return line
    return row_line(line.row_offset_m, line.row_heading_rad, line.row_end_m, spacing=math.nan)


def test_a_gap_in_the_row_is_not_its_end():
    m, world = mission(), World(x=0.5, gap=(2.0, 3.0), end=30.0)
    states, cmd = drive(m, world, frames=300)  # the robot crosses the gap (perception reports no end there)
    assert world.x > 3.5 and states == [State.FOLLOW] and m.row_end is None and cmd.stop is None


def test_row_end_estimates_below_the_confidence_are_ignored():
    m = mission(min_end_confidence=0.95)
    m.step(0.0, row_line(0.0, 0.0, end=2.4), True, Pose(0, 0, 0, 0), DT)
    assert m.row_end is None and m.state is State.FOLLOW


def test_false_ends_seen_from_the_blind_zone_do_not_move_the_end_it_drives_to():
    """In the last 2 m the camera cannot see the end; frames that report one 2.2 m ahead (the sim's
    headland weeds seen by a low-confidence frame) must not outvote the end seen before."""
    def camera(world):
        to_end = END - world.x
        if 0.9 < to_end < 1.9:  # the blind zone: a run of frames with a far, false end
            return row_line(0.0, 0.0, end=2.2)
        return world.camera()

    m, world = mission(), World()
    states, cmd = drive(m, world, camera=camera)
    assert states == [State.FOLLOW, State.END_APPROACH, State.AT_END, State.DONE]
    assert world.x - END == pytest.approx(m.p.end_offset_m, abs=0.03)


def _approach_camera(offset: float, heading_deg: float, far_past_end: float):
    """The fake camera, but 0.3–1.9 m before the end (the row leaving the view) a line of this offset and
    heading whose curve reaches ``far_past_end`` m past the row's end."""
    def camera(world):
        to_end = END - world.x
        if 0.3 < to_end < 1.9:
            return row_line(offset, math.radians(heading_deg), far=to_end + far_past_end)
        return world.camera()
    return camera


def test_lines_fitted_past_the_row_end_do_not_steer_the_approach():
    """Near the end the row is out of view but frames still find lines — headland weeds, a neighbouring row
    seen at an angle: in the sim, curves 1.5–1.9 m past the end at 7–27°, which turned the base 10° towards
    the next row and into the row beyond it. They are driven like lost frames."""
    m, world = mission(), World()
    states, cmd = drive(m, world, camera=_approach_camera(-0.04, 15.0, far_past_end=1.5))
    assert states == [State.FOLLOW, State.END_APPROACH, State.AT_END, State.DONE]
    assert world.x - END == pytest.approx(m.p.end_offset_m, abs=0.03)
    assert abs(world.y) < 0.01 and abs(world.yaw) < math.radians(1)


def test_the_rows_own_lines_still_steer_the_approach():
    """A curve that ends by the row's end is the row: the base follows what it says (here 5 cm to the left)."""
    m, world = mission(), World()
    drive(m, world, camera=_approach_camera(0.05, 0.0, far_past_end=0.15))
    assert world.y > 0.02


@pytest.mark.parametrize("state_frames", [60, 200, 420, 760])  # FOLLOW, END_APPROACH, TURN, ENTER
def test_stale_odometry_stops_the_robot_where_it_is_needed(state_frames):
    m, world = mission(at_row_end="serpentine", rows=3), World(x=2.0)
    states, cmd = drive(m, world, odometry=lambda k: k < state_frames)
    if states[-1] is State.FOLLOW:  # following needs no odometry: it goes on to the end and stops short
        pytest.fail(f"stopped in FOLLOW: {cmd}")
    assert cmd.stop is not None
    if cmd.stop.reason is StopReason.ODOM_LOST:
        assert m.needs_odometry and (cmd.v, cmd.w) == (0.0, 0.0)
    else:  # lost while following: the end came near without odometry to drive the blind zone
        assert cmd.stop.reason is StopReason.ROW_END and "no odometry" in m.reason


def test_stale_odometry_is_measured_against_the_line_clock():
    m = mission()
    m.step(10.0, row_line(0.0, 0.0, end=2.0), True, Pose(0, 0, 0, 10.0), DT)
    assert m.state is State.END_APPROACH
    cmd = m.step(10.0 + m.p.odom_timeout_s + 0.01, NO_ROW, False, Pose(0, 0, 0, 10.0), DT)
    assert cmd.stop.reason is StopReason.ODOM_LOST


def test_without_odometry_the_robot_follows_and_stops_before_the_blind_zone():
    m, world = mission(), World()
    states, cmd = drive(m, world, odometry=lambda k: False)
    assert states == [State.FOLLOW, State.DONE] and cmd.stop.reason is StopReason.ROW_END
    assert END - world.x == pytest.approx(m.p.approach_distance_m - m.p.end_offset_m, abs=0.05)


def test_no_new_row_after_the_turn_stops_the_robot():
    m, world = mission(at_row_end="turn_left"), World(x=2.0)
    seen_turn = []

    def camera(w: World) -> CropRowLine:
        if m.state in (State.TURN, State.ENTER) or seen_turn:
            seen_turn.append(1)
            return NO_ROW
        return w.camera()

    states, cmd = drive(m, world, camera=camera)
    assert states[-1] is State.ENTER and cmd.stop.reason is StopReason.LOST and "next row" in cmd.stop.detail


def test_which_states_expect_the_row_and_need_odometry():
    m = mission(at_row_end="serpentine")
    assert m.expects_row and not m.needs_odometry  # FOLLOW
    for state, row, odom in ((State.END_APPROACH, False, True), (State.TURN, False, True),
                             (State.ENTER, False, True), (State.DONE, False, False)):
        m.state = state
        assert (m.expects_row, m.needs_odometry) == (row, odom), state


def test_reset_starts_a_new_mission():
    m, world = mission(at_row_end="serpentine", rows=2), World(x=2.0)
    drive(m, world)
    assert m.state is State.DONE
    m.reset()
    assert (m.state, m.rows_done, m.turns, m.row_end) == (State.FOLLOW, 0, 0, None)


@pytest.mark.parametrize("kw, words", [
    (dict(at_row_end="reverse"), "at_row_end must be one of"),
    (dict(first_turn="up"), "first_turn"),
    (dict(at_row_end="serpentine", headland_width_m=1.0), "headland_width_m is 1.0"),
])
def test_bad_parameters_are_refused_naming_them(kw, words):
    with pytest.raises(ValueError, match=words):
        MissionParams(**kw)


def test_dead_reckoned_row_errors_follow_the_robot():
    ref = RowRef(Pose(0.0, 0.0, 0.0, 0.0), 0.1, 0.0, 0.0)  # row 10 cm left, parallel
    off, heading, _ = ref.errors_at(Pose(2.0, 0.05, math.radians(5), 0.0))
    assert off == pytest.approx(0.05 * math.cos(math.radians(5)), abs=1e-3)
    assert heading == pytest.approx(-math.radians(5))
    bent = RowRef(Pose(0.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.04)  # a 25 m radius bending left
    off, heading, _ = bent.errors_at(Pose(3.0, 0.0, 0.0, 0.0))
    assert off == pytest.approx(0.5 * 0.04 * 9, abs=0.01) and heading == pytest.approx(0.12, abs=0.005)


def test_the_blind_zone_row_comes_from_the_path_not_the_last_fit():
    track = [(Pose(x, 0.0, 0.0, 0.0), 0.0, 0.05, math.nan) for x in (i * 0.0133 for i in range(75))]
    ref = path_ref(track)  # the last fits said 3° off; the path (straight along x) says 0°
    assert abs(ref.heading) < 1e-6 and abs(ref.offset) < 1e-6
