"""The temporal prior (``croprow_perception.rowline.tracking``): gate, hold, reset — in-process, exact."""
from __future__ import annotations

import math
from dataclasses import replace

import pytest

from croprow_control.law import ControlParams, RowController, SafetyMonitor, usable
from croprow_control.mission import Mission, MissionParams
from croprow_msgs_py.line import CropRowLine
from croprow_perception.rowline.tracking import RowTracker, TrackParams, Verdict

pytestmark = [pytest.mark.unit]

W, H = 640, 360


def row(i: int, offset_m: float = 0.0, heading_deg: float = 0.0, lx2: float = 320.0, curve: bool = True,
        fps: float = 30.0) -> CropRowLine:
    """Frame ``i`` of a 30 Hz video: a found row (with a ground curve unless ``curve`` is False)."""
    t = 1_000 * 10**9 + int(i * 1e9 / fps)
    ground = dict(row_offset_m=offset_m, row_heading_rad=math.radians(heading_deg), row_curvature=0.0,
                  curve_confidence=0.9, curve_near_m=1.2, curve_far_m=6.0, row_end_m=5.0,
                  row_end_confidence=0.8, row_spacing_m=0.6) if curve else {}
    return CropRowLine(t // 10**9, t % 10**9, "cam", W, H, True, lx2 - 20.0, lx2, 0.8, **ground)


def run(tracker: RowTracker, lines) -> list[tuple[CropRowLine, Verdict]]:
    return [tracker.update(ln) for ln in lines]


def test_a_single_jump_to_the_neighbouring_row_gets_confidence_zero_and_the_track_goes_on():
    frames = [row(0, 0.02), row(1, 0.025), row(2, 0.6), row(3, 0.03), row(4, 0.035)]  # frame 2: the next row
    out = run(RowTracker(), frames)
    assert [v for _, v in out] == [Verdict.STARTED, Verdict.ACCEPTED, Verdict.GATED, Verdict.ACCEPTED,
                                   Verdict.ACCEPTED]
    gated = out[2][0]
    assert (gated.confidence, gated.curve_confidence, gated.row_end_confidence) == (0.0, 0.0, 0.0)
    # what was seen is still published (bags and echo show it); only the confidences say "do not act"
    assert (gated.lx1, gated.lx2, gated.row_offset_m) == (frames[2].lx1, frames[2].lx2, pytest.approx(0.6))
    assert out[3][0] == frames[3]  # accepted lines pass unchanged


def test_a_row_that_persists_restarts_the_track_after_reset_after_frames():
    frames = [row(0, 0.0), row(1, 0.0)] + [row(i, 0.5 + 0.005 * i) for i in range(2, 7)]
    out = run(RowTracker(TrackParams(reset_after=3)), frames)
    assert [v for _, v in out] == [Verdict.STARTED, Verdict.ACCEPTED, Verdict.GATED, Verdict.GATED, Verdict.RESET,
                                   Verdict.ACCEPTED, Verdict.ACCEPTED]
    assert out[4][0].confidence == 0.8


def test_jumps_that_disagree_with_each_other_never_restart_the_track():
    frames = [row(0, 0.0)] + [row(i, 0.5 if i % 2 else -0.5) for i in range(1, 10)]
    out = run(RowTracker(TrackParams(reset_after=2, max_age_s=5.0)), frames)
    assert [v for _, v in out][1:] == [Verdict.GATED] * 9


def test_heading_gate_and_image_gate_for_rows_without_a_curve():
    out = run(RowTracker(), [row(0, heading_deg=0.0), row(1, heading_deg=12.0), row(2, heading_deg=4.0)])
    assert [v for _, v in out] == [Verdict.STARTED, Verdict.GATED, Verdict.ACCEPTED]
    image_only = [row(0, lx2=320, curve=False), row(1, lx2=340, curve=False), row(2, lx2=420, curve=False)]
    out = run(RowTracker(), image_only)  # gate_image 0.1 × 640 px = 64 px
    assert [v for _, v in out] == [Verdict.STARTED, Verdict.ACCEPTED, Verdict.GATED]


def test_missed_rows_pass_and_an_old_track_is_forgotten():
    missed = CropRowLine(1000, 50_000_000, "cam", W, H, False)
    tracker = RowTracker(TrackParams(max_age_s=0.5))
    out = run(tracker, [row(0, 0.0), missed, row(10, 0.4), row(30, 0.4)])  # frame 30 is 1 s after the track
    assert [v for _, v in out] == [Verdict.STARTED, Verdict.MISSED, Verdict.GATED, Verdict.STARTED]
    assert out[1][0] is missed
    assert tracker.counts[Verdict.GATED] == 1 and tracker.counts[Verdict.STARTED] == 2


def test_disabled_tracking_passes_everything_unchanged():
    frames = [row(0, 0.0), row(1, 0.6)]
    out = run(RowTracker(TrackParams(enabled=False)), frames)
    assert [v for _, v in out] == [Verdict.OFF, Verdict.OFF] and [ln for ln, _ in out] == frames


@pytest.mark.parametrize("bad", [dict(gate_offset_m=0.0), dict(gate_heading_deg=-1.0), dict(reset_after=0),
                                 dict(max_age_s=0.0)])
def test_invalid_parameters_are_refused(bad):
    with pytest.raises(ValueError, match="track:"):
        TrackParams(**bad)


def _commands(tracker: RowTracker | None, frames) -> list[tuple[float, float]]:
    """The controller's commands (its safety monitor, mission and law, no ROS) for these lines."""
    law = RowController(ControlParams())
    mission, safety = Mission(MissionParams(), law), SafetyMonitor()
    out = []
    for seen in frames:
        line = tracker.update(seen)[0] if tracker else seen
        good = safety.observe(line.stamp, line, usable(line, law.p))
        cmd = mission.step(line.stamp, line, good, None, 1 / 30)
        out.append((cmd.v, cmd.w))
    return out


def test_a_gated_frame_holds_the_controllers_command():
    frames = [replace(row(i, 0.05 if i != 30 else 0.65), row_end_m=math.nan) for i in range(40)]
    held = _commands(RowTracker(), frames)
    assert held[30] == held[29] == held[31]  # the command is held through the broken frame
    ungated = _commands(None, frames)
    assert ungated[:30] == held[:30] and ungated[30][1] > ungated[29][1]  # else: a turn towards the other row


def test_with_no_track_an_unsure_line_steers_nothing_until_it_persists():
    unsure = [replace(row(i, 0.02 + 0.002 * i), confidence=0.3) for i in range(4)]
    out = run(RowTracker(TrackParams(reset_after=3)), unsure)
    assert [v for _, v in out] == [Verdict.PENDING, Verdict.PENDING, Verdict.STARTED, Verdict.ACCEPTED]
    assert [ln.confidence for ln, _ in out] == [0.0, 0.0, 0.3, 0.3]


def test_unsure_lines_that_disagree_never_start_a_track():
    jumping = [replace(row(i, 0.6 * (i % 2)), confidence=0.3) for i in range(6)]
    out = run(RowTracker(), jumping)
    assert all(v is Verdict.PENDING for _, v in out) and all(ln.confidence == 0.0 for ln, _ in out)


def test_after_a_gap_the_track_starts_again_only_from_a_sure_line():
    tracker = RowTracker(TrackParams(max_age_s=0.5))
    first = run(tracker, [row(0), row(1)])
    later = run(tracker, [replace(row(60, 0.3), confidence=0.2), row(61, 0.3)])  # 2 s later: the track is gone
    assert [v for _, v in first + later] == [Verdict.STARTED, Verdict.ACCEPTED, Verdict.PENDING, Verdict.STARTED]


def test_start_confidence_is_validated():
    with pytest.raises(ValueError, match="start_confidence"):
        TrackParams(start_confidence=1.5)
