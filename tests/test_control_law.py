"""The pure control law and safety monitor (no ROS)."""
import math

import pytest

from croprow_control.law import ControlParams, RowController, SafetyMonitor, SafetyParams, StopReason, rate_limit
from croprow_msgs_py.line import CropRowLine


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
    c = RowController(ControlParams(max_angular_accel=1e9))
    line = CropRowLine(0, 0, "", 640, 360, True, 250, 300)  # row left of the robot, turning left
    assert c.update(line.theta_rad, line.offset, 0.03)[1] > 0


def test_proportional_law_matches_equation_5():
    p = ControlParams(alpha=0.8, w1=1.5, w2=2.0, max_angular_accel=1e9, max_linear_accel=1e9)
    c = RowController(p)
    v, w = c.update(0.1, -0.05, 0.033)
    assert v == pytest.approx(p.linear_speed)
    assert w == pytest.approx(0.8 * (1.5 * 0.1 + 2.0 * -0.05))


def test_limits_clamp_speed_and_acceleration():
    c = RowController(ControlParams(alpha=100.0, max_angular=1.0, max_angular_accel=1.0))
    _, w = c.update(1.0, 0.0, 0.1)
    assert w == pytest.approx(0.1)  # 1 rad/s² × 0.1 s
    for _ in range(30):
        _, w = c.update(1.0, 0.0, 0.1)
    assert w == pytest.approx(1.0)
    assert rate_limit(0.0, 5.0, 2.0, 0.5) == pytest.approx(1.0)


def test_lowpass_and_integral():
    c = RowController(ControlParams(alpha=1.0, w1=1.0, w2=0.0, input_lowpass=0.5, ki=1.0,
                                    max_angular_accel=1e9))
    _, w0 = c.target(0.2, 0.0, 0.1)
    _, w1 = c.target(0.0, 0.0, 0.1)  # filtered input halves, integral keeps a memory
    assert w0 == pytest.approx(0.2 + 0.02)
    assert w1 == pytest.approx(0.1 + 0.03)


def test_invalid_parameters():
    with pytest.raises(ValueError, match="max_angular"):
        ControlParams(max_angular=0)
    with pytest.raises(ValueError, match="input_lowpass"):
        ControlParams(input_lowpass=1.0)


def test_safety_stale_lost_and_recovery():
    s = SafetyMonitor(SafetyParams(stale_timeout=0.5, min_confidence=0.3, max_bad_frames=3))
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
    s = SafetyMonitor(SafetyParams(stale_timeout=0.5))
    assert not s.observe(10.0, _line(100.0))
    stop = s.reason_to_stop(10.0)
    assert stop.reason is StopReason.IMPLAUSIBLE and "in the future" in stop.detail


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
    ctl = RowController(ControlParams(law="curve", max_angular_accel=1e9, max_linear_accel=1e9))
    v, w = ctl.follow(_curve_line(0.0, 0.0, 0.05), 0.1)
    assert v == pytest.approx(0.4) and w == pytest.approx(0.0)  # v was 0 before this command: no feed-forward yet
    v, w = ctl.follow(_curve_line(0.0, 0.0, 0.05), 0.1)
    assert w == pytest.approx(0.4 * 0.05)
    paper = RowController(ControlParams(law="paper", max_angular_accel=1e9))
    line = CropRowLine(0, 0, "", 640, 360, True, 300, 340)
    assert paper.follow(line, 0.03)[1] == pytest.approx(3.0 * (line.theta_rad + 2.5 * line.offset))
    with pytest.raises(ValueError, match="law"):
        ControlParams(law="magic")
