"""The FollowRow action's decisions (croprow_control/goal.py): which goals start, feedback, outcomes."""
from __future__ import annotations

import math

import pytest

from croprow_control.goal import FIRST_LINE_TIMEOUT_S, Code, GoalRefused, GoalRun, mission_for_goal, refused
from croprow_control.law import Stop, StopReason
from croprow_control.mission import MissionParams, State
from croprow_msgs_py.line import CropRowLine

pytestmark = [pytest.mark.unit]


def test_codes_are_the_actions():
    from croprow_interfaces.action import FollowRow

    for code in Code:
        assert getattr(FollowRow.Result, f"CODE_{code.name}") == code.value
    assert {c.name for c in Code} == {k[5:] for k in dir(FollowRow.Result) if k.startswith("CODE_")}


def test_a_goal_takes_its_values_and_the_parameters_for_empty_ones():
    base = MissionParams(at_row_end="stop", first_turn="right", rows=7)
    p = mission_for_goal(base, 3, "serpentine", "")
    assert (p.at_row_end, p.rows, p.first_turn) == ("serpentine", 3, "right")
    assert p.headland_width_m == base.headland_width_m
    p = mission_for_goal(base, 1)
    assert (p.at_row_end, p.rows) == ("stop", 7)  # the parameter's mode; rows only steer serpentine
    assert mission_for_goal(base, 2, "turn_left").at_row_end == "turn_left"
    assert mission_for_goal(base, 0, "serpentine", "left").rows == 0  # until cancelled


@pytest.mark.parametrize("rows, at_row_end, first_turn, says", [
    (1, "sideways", "", "at_row_end must be one of stop, turn_left, turn_right, serpentine"),
    (3, "serpentine", "up", "first_turn must be left, right"),
    (3, "stop", "", "at_row_end 'stop' drives 1 row(s): rows must be 1 (got 3)"),
    (0, "stop", "", "rows must be 1 (got 0)"),
    (1, "turn_left", "", "rows must be 2"),
    (20000, "serpentine", "", "rows must be within 0..10000"),
])
def test_invalid_goals_are_refused_with_what_is_wrong(rows, at_row_end, first_turn, says):
    with pytest.raises(GoalRefused, match=None) as err:
        mission_for_goal(MissionParams(), rows, at_row_end, first_turn)
    assert says in str(err.value)
    assert refused(str(err.value)).code is Code.REJECTED


def test_a_turn_that_does_not_fit_the_headland_is_refused():
    with pytest.raises(GoalRefused, match="headland_width_m"):
        mission_for_goal(MissionParams(headland_width_m=1.0), 3, "serpentine")


def _run(rows=3) -> GoalRun:
    return GoalRun(rows, mission_for_goal(MissionParams(), rows, "serpentine"), started=100.0)


def test_done_when_the_mission_stopped_at_the_last_rows_end():
    run = _run()
    assert run.stopped(Stop(StopReason.ROW_END), State.AT_END, 1, "", True) is None  # a turn follows
    assert run.stopped(Stop(StopReason.NO_LINE), State.FOLLOW, 1, "", True) is None
    out = run.stopped(Stop(StopReason.ROW_END, "3 row(s)"), State.DONE, 3, "3 row(s) driven", True)
    assert out.code is Code.DONE and out.rows_completed == 3 and "3 row(s) driven" in out.reason
    assert run.cancel(3) is out and not run.active  # the first outcome stays


def test_a_mission_that_stopped_short_is_not_done():
    run = _run()
    out = run.tick(101.0, Stop(StopReason.ROW_END), State.DONE, 1, "row spacing unknown", True)
    assert out.code is Code.LOST and "after 1 of 3" in out.reason and "row spacing unknown" in out.reason
    run = _run()
    out = run.tick(101.0, None, State.DONE, 0, "row end ahead; no odometry", False)
    assert out.code is Code.ODOM_LOST
    run = GoalRun(0, mission_for_goal(MissionParams(), 0, "serpentine"), 0.0)  # unlimited: never done
    assert run.tick(1.0, None, State.DONE, 4, "row spacing unknown", True).code is Code.LOST


@pytest.mark.parametrize("reason, code", [
    (StopReason.LOST, Code.LOST), (StopReason.STALE, Code.STALE), (StopReason.IMPLAUSIBLE, Code.IMPLAUSIBLE),
    (StopReason.ODOM_LOST, Code.ODOM_LOST), (StopReason.ESTOP, Code.ESTOP), (StopReason.DISARMED, Code.DISARMED),
    (StopReason.LATCHED, Code.DISARMED), (StopReason.SHUTDOWN, Code.DISARMED)])
def test_a_stop_aborts_with_its_code_and_text(reason, code):
    run = _run()
    for x in (0.0, 0.4, 0.8):
        run.odometry(x, 0.0)
    out = run.stopped(Stop(reason, "0.61 s old"), State.FOLLOW, 1, "", True)
    assert out.code is code and out.reason == f"{reason.value} (0.61 s old)"
    assert out.rows_completed == 1 and out.distance_m == pytest.approx(0.8)


def test_no_first_line_aborts_as_stale_after_the_timeout():
    run = _run()
    waiting = Stop(StopReason.NO_LINE, "armed")
    assert run.tick(100.0 + FIRST_LINE_TIMEOUT_S - 0.1, waiting, State.FOLLOW, 0, "", True) is None
    out = run.tick(100.0 + FIRST_LINE_TIMEOUT_S + 0.1, waiting, State.FOLLOW, 0, "", True)
    assert out.code is Code.STALE and "no crop-row line" in out.reason


def test_distance_skips_odometry_resets_and_feedback_has_nan_for_the_unknown():
    run = _run()
    for x in (0.0, 0.1, 0.2, 5.0, 5.1):  # 0.2 → 5.0: odometry reset
        run.odometry(x, 0.0)
    assert run.distance_m == pytest.approx(0.3)
    f = run.feedback(State.FOLLOW, 0, None, None)
    assert f.state == "FOLLOW" and math.isnan(f.lateral_error_m) and math.isnan(f.to_row_end_m)
    line = CropRowLine(1, 0, "cam", 640, 360, True, 300.0, 330.0, 0.8, row_offset_m=0.05, row_heading_rad=0.02,
                       row_curvature=0.0, curve_confidence=0.9, curve_near_m=1.2, curve_far_m=7.0)
    f = run.feedback(State.TURN, 1, line, 1.25)
    assert (f.state, f.row_index, f.lateral_error_m, f.heading_error_rad, f.to_row_end_m) == \
        ("TURN", 1, 0.05, 0.02, 1.25)


def test_parameters_set_during_a_goal_keep_the_goals_values():
    run = _run()
    p = run.over(MissionParams(at_row_end="stop", headland_width_m=4.0))
    assert (p.at_row_end, p.rows, p.headland_width_m) == ("serpentine", 3, 4.0)
