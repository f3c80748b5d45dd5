"""The pure control law and safety monitor (no ROS)."""
import math

import pytest

from croprow_control.law import (
    Arming,
    ControlParams,
    RowController,
    SafetyMonitor,
    SafetyParams,
    Stop,
    StopReason,
    rate_limit,
)
from croprow_msgs_py.line import CropRowLine

pytestmark = [pytest.mark.unit]


def _line(t: float, found: bool = True, confidence: float = 0.9, **kw) -> CropRowLine:
    sec = int(t)
    return CropRowLine(sec, int(round((t - sec) * 1e9)), "cam", 640, 360, found,
                       kw.get("lx1", 320.0), kw.get("lx2", 320.0), confidence)


def test_error_signs_follow_rep103():
    # row's bottom right of centre → negative ΔLx2 → turn right (ω < 0)
    assert CropRowLine(0, 0, "", 640, 360, True, 320, 480).offset < 0
    # far end leaning left (Lx1 < Lx2) → positive Δθ → turn left (ω > 0)
    th = CropRowLine(0, 0, "", 640, 360, True, 300, 340).theta_rad
    assert th == pytest.approx(math.atan(40 / 360))
    c = RowController(ControlParams(max_angular_accel_radps2=1e9))
    line = CropRowLine(0, 0, "", 640, 360, True, 250, 300)  # row left of the robot, turning left
    assert c.update(line.theta_rad, line.offset, 0.03)[1] > 0


def test_proportional_law_matches_equation_5():
    p = ControlParams(alpha=0.8, w1=1.5, w2=2.0, max_angular_accel_radps2=1e9, max_linear_accel_mps2=1e9)
    c = RowController(p)
    v, w = c.update(0.1, -0.05, 0.033)
    assert v == pytest.approx(p.linear_speed_mps)
    assert w == pytest.approx(0.8 * (1.5 * 0.1 + 2.0 * -0.05))


def test_limits_clamp_speed_and_acceleration():
    c = RowController(ControlParams(alpha=100.0, max_angular_radps=1.0, max_angular_accel_radps2=1.0))
    _, w = c.update(1.0, 0.0, 0.1)
    assert w == pytest.approx(0.1)  # 1 rad/s² × 0.1 s
    for _ in range(30):
        _, w = c.update(1.0, 0.0, 0.1)
    assert w == pytest.approx(1.0)
    assert rate_limit(0.0, 5.0, 2.0, 0.5) == pytest.approx(1.0)


def test_lowpass_and_integral():
    c = RowController(ControlParams(alpha=1.0, w1=1.0, w2=0.0, input_lowpass=0.5, ki=1.0,
                                    max_angular_accel_radps2=1e9))
    _, w0 = c.target(0.2, 0.0, 0.1)
    _, w1 = c.target(0.0, 0.0, 0.1)  # filtered input halves, integral keeps a memory
    assert w0 == pytest.approx(0.2 + 0.02)
    assert w1 == pytest.approx(0.1 + 0.03)


def test_invalid_parameters():
    with pytest.raises(ValueError, match="max_angular_radps"):
        ControlParams(max_angular_radps=0)
    with pytest.raises(ValueError, match="input_lowpass"):
        ControlParams(input_lowpass=1.0)


def test_safety_stale_lost_and_recovery():
    s = SafetyMonitor(SafetyParams(stale_timeout_s=0.5, min_confidence=0.3, max_bad_frames=3))
    assert s.reason_to_stop(0.0).reason is StopReason.NO_LINE
    assert s.observe(1.0, _line(0.98))
    assert s.reason_to_stop(1.2) is None
    stop = s.reason_to_stop(1.49)  # measured from the image stamp 0.98
    assert stop.reason is StopReason.STALE and "0.51 s old" in str(stop)
    for t in (1.5, 1.55, 1.6):
        assert not s.observe(t, _line(t, found=False))
    stop = s.reason_to_stop(1.61)
    assert stop.reason is StopReason.LOST and str(stop) == "crop row lost or low confidence (3 frames)"
    assert s.observe(1.7, _line(1.7)) and s.reason_to_stop(1.71) is None
    assert not s.observe(1.8, _line(1.8, confidence=0.1))  # low confidence counts as bad


@pytest.mark.parametrize("hostile", [
    {"lx1": math.nan, "lx2": 320.0}, {"confidence": math.inf}, {"confidence": math.nan}, {"lx1": 1e30},
    {"lx2": 5000.0},
])
def test_an_implausible_line_stops_at_once_and_a_good_one_resumes(hostile):
    s = SafetyMonitor()
    assert s.observe(1.0, _line(1.0)) and s.reason_to_stop(1.0) is None
    bad = CropRowLine(1, 10_000_000, "cam", 640, 360, True, hostile.get("lx1", 320.0), hostile.get("lx2", 320.0),
                      hostile.get("confidence", 0.9))
    assert not s.observe(1.01, bad)
    assert s.reason_to_stop(1.02).reason is StopReason.IMPLAUSIBLE
    assert s.observe(1.05, _line(1.05)) and s.reason_to_stop(1.05) is None


def test_a_line_stamped_in_the_future_is_not_fresh():
    s = SafetyMonitor(SafetyParams(stale_timeout_s=0.5))
    assert not s.observe(10.0, _line(100.0))
    stop = s.reason_to_stop(10.0)
    assert stop.reason is StopReason.IMPLAUSIBLE and "in the future" in stop.detail


def _watch(s: SafetyMonitor, t0: float, t1: float, step: float = 0.05, line_every: float | None = None):
    """The node's watchdog from t0 to t1 (lines every ``line_every`` s, or none): the reasons seen."""
    seen, t, next_line = [], t0, t0
    while t < t1:
        if line_every is not None and t >= next_line:
            s.observe(t, _line(t))
            next_line += line_every
        stop = s.reason_to_stop(t)
        seen.append(stop.reason if stop else None)
        t = round(t + step, 6)
    return seen


def test_an_outage_longer_than_rearm_after_s_latches_until_a_new_monitor():
    s = SafetyMonitor(SafetyParams(stale_timeout_s=0.5, rearm_after_s=2.0))
    _watch(s, 0.0, 1.0, line_every=0.05)
    assert s.reason_to_stop(1.0) is None
    seen = _watch(s, 1.0, 6.0)  # 5 s without a line: stale after 0.5 s, latched 2 s after that
    assert StopReason.STALE in seen and seen[-1] is StopReason.LATCHED
    first = 1.0 + 0.05 * seen.index(StopReason.LATCHED)
    assert 3.5 < first <= 3.6  # stale from 1.5x, latched when the stop has lasted over 2 s
    assert s.outage_s(first) == pytest.approx(first - 1.5, abs=0.06)
    stop = s.reason_to_stop(6.0)
    assert "crop-row line is stale for" in stop.detail and "rearm_after_s 2 s" in stop.detail
    assert set(_watch(s, 6.0, 8.0, line_every=0.05)) == {StopReason.LATCHED}  # good lines change nothing
    fresh = SafetyMonitor(s.p)  # what arming again does
    assert set(_watch(fresh, 8.0, 9.0, line_every=0.05)[1:]) == {None}


def test_a_shorter_outage_resumes_and_a_lost_or_implausible_line_latches_too():
    s = SafetyMonitor(SafetyParams(stale_timeout_s=0.5, max_bad_frames=3, rearm_after_s=2.0))
    _watch(s, 0.0, 1.0, line_every=0.05)
    seen = _watch(s, 1.0, 3.0)  # 2 s gap: a stop of ~1.5 s
    assert StopReason.STALE in seen and StopReason.LATCHED not in seen
    assert _watch(s, 3.0, 4.0, line_every=0.05)[-1] is None and s.outage_s(4.0) == 0.0
    for t in [4.0 + 0.1 * k for k in range(25)]:  # 2.5 s of frames without a row
        s.observe(t, _line(t, found=False))
        last = s.reason_to_stop(t)
    assert last.reason is StopReason.LATCHED and "lost" in last.detail
    s = SafetyMonitor(SafetyParams(rearm_after_s=1.0))
    for t in [0.1 * k for k in range(15)]:
        s.observe(t, CropRowLine(0, int(t * 1e9), "cam", 640, 360, True, float("nan"), 320.0, 0.9))
        last = s.reason_to_stop(t)
    assert last.reason is StopReason.LATCHED and "implausible" in last.detail


def test_rearm_after_s_zero_never_latches_and_no_line_yet_is_no_outage():
    s = SafetyMonitor(SafetyParams(rearm_after_s=0.0))
    _watch(s, 0.0, 1.0, line_every=0.05)
    assert StopReason.LATCHED not in _watch(s, 1.0, 20.0)
    assert _watch(s, 20.0, 21.0, line_every=0.05)[-1] is None
    waiting = SafetyMonitor(SafetyParams(rearm_after_s=0.5))
    assert set(_watch(waiting, 0.0, 10.0)) == {StopReason.NO_LINE}  # armed before perception is up
    # a headland turn drives blind: its lost row is no stop and no outage
    blind = SafetyMonitor(SafetyParams(rearm_after_s=0.5, max_bad_frames=1))
    for t in [0.1 * k for k in range(20)]:
        blind.observe(t, _line(t, found=False))
        assert blind.reason_to_stop(t, blind=True) is None
    assert blind.reason_to_stop(2.0).reason is StopReason.LOST


@pytest.mark.parametrize("value", [-1.0, math.nan, math.inf])
def test_rearm_after_s_is_validated(value):
    with pytest.raises(ValueError, match="rearm_after_s"):
        SafetyParams(rearm_after_s=value)


def test_arming_the_estop_holds_refuses_and_needs_a_new_arm():
    a = Arming(armed=True)
    assert a.set_estop(False) is None and a.armed  # released: nothing happens
    stop = a.set_estop(True)
    assert stop.reason is StopReason.ESTOP and not a.armed
    assert a.set_estop(True) is None  # held: the zero was commanded when it was pressed
    assert "emergency stop is pressed" in a.arm() and not a.armed
    assert a.set_estop(False) is None and not a.armed  # released: still disarmed
    assert a.why.reason is StopReason.DISARMED and "arm again" in a.why.detail
    assert a.arm() is None and a.armed and a.why is None
    a.disarm(Stop(StopReason.SHUTDOWN, "SIGTERM"))
    assert a.arm() == "refused: shutting down" and not a.armed
    fresh = Arming()
    assert not fresh.armed and fresh.why.reason is StopReason.DISARMED and fresh.estop is None
    assert fresh.set_estop(True).reason is StopReason.ESTOP  # pressed at start: disarmed, arming refused
    assert fresh.arm() is not None


def _curve_line(offset, heading, curvature, confidence=0.9):
    return CropRowLine(1, 0, "cam", 640, 360, True, 320.0, 320.0, 0.9, row_offset_m=offset, row_heading_rad=heading,
                       row_curvature=curvature, curve_confidence=confidence, curve_near_m=1.2, curve_far_m=7.0)


def test_curve_law_feeds_curvature_forward_and_turns_towards_the_row():
    from croprow_control.law import curve_law, pursuit_law, usable

    p = ControlParams(law="curve", k_heading=4.5, k_offset=3.0)
    assert curve_law(0.4, 0.0, 0.0, 0.05, p) == pytest.approx(0.4 * 0.05)  # a bend left: ω = v·κ
    assert curve_law(0.4, 0.1, 0.0, 0.0, p) > 0  # row left of the robot → turn left
    assert curve_law(0.4, 0.0, -0.1, 0.0, p) < 0  # row turning right → turn right
    assert curve_law(0.4, 0.1, 0.02, 0.01, p) == pytest.approx(0.4 * 0.01 + 4.5 * 0.02 + 3.0 * 0.1)
    # pure pursuit of a straight row 0.2 m left, L = 1 m: the goal is (√0.96, 0.2) → ω = 2·v·0.2/L²
    assert pursuit_law(0.4, 0.2, 0.0, 0.0, 1.0) == pytest.approx(2 * 0.4 * 0.2)
    assert usable(_curve_line(0.0, 0.0, 0.0), p) and not usable(_curve_line(0.0, 0.0, 0.0, confidence=0.1), p)
    no_curve = CropRowLine(1, 0, "cam", 640, 360, True, 320.0, 320.0, 0.9)
    assert not usable(no_curve, p) and usable(no_curve, ControlParams(law="paper"))


def test_the_controller_follows_the_chosen_law():
    ctl = RowController(ControlParams(law="curve", max_angular_accel_radps2=1e9, max_linear_accel_mps2=1e9))
    v, w = ctl.follow(_curve_line(0.0, 0.0, 0.05), 0.1)
    assert v == pytest.approx(0.4) and w == pytest.approx(0.0)  # v was 0 before this command: no feed-forward yet
    v, w = ctl.follow(_curve_line(0.0, 0.0, 0.05), 0.1)
    assert w == pytest.approx(0.4 * 0.05)
    paper = RowController(ControlParams(law="paper", max_angular_accel_radps2=1e9))
    line = CropRowLine(0, 0, "", 640, 360, True, 300, 340)
    assert paper.follow(line, 0.03)[1] == pytest.approx(3.0 * (line.theta_rad + 2.5 * line.offset))
    with pytest.raises(ValueError, match="law"):
        ControlParams(law="magic")
