"""The pure control law and safety monitor (no ROS)."""
import math

import pytest

from croprow_control.law import ControlParams, RowController, SafetyMonitor, SafetyParams, rate_limit, row_errors


def test_error_signs_follow_rep103():
    # row's bottom right of centre → negative ΔLx2 → turn right (ω < 0)
    _, d = row_errors(320, 480, 640, 360)
    assert d < 0
    # far end leaning left (Lx1 < Lx2) → positive Δθ → turn left (ω > 0)
    th, _ = row_errors(300, 340, 640, 360)
    assert th == pytest.approx(math.atan(40 / 360))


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
    assert "no crop-row line" in s.reason_to_stop(0.0)
    assert s.observe(1.0, True, 0.9, stamp=0.98)
    assert s.reason_to_stop(1.2) is None
    assert "stale" in s.reason_to_stop(1.49)  # measured from the image stamp 0.98
    for t in (1.5, 1.55, 1.6):
        assert not s.observe(t, False, 0.0, stamp=t)
    assert "lost" in s.reason_to_stop(1.61) and "(3 frames)" in s.reason_to_stop(1.61)
    assert s.observe(1.7, True, 0.9, stamp=1.7) and s.reason_to_stop(1.71) is None
    assert not s.observe(1.8, True, 0.1, stamp=1.8)  # low confidence counts as bad
    assert not s.observe(1.9, True, float("nan"), stamp=1.9)
