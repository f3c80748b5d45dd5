"""Temporal prior for video: the row of the last frames gates the next one (pure, no ROS).

One broken mask (a shadow band, a weed patch, a blurred frame) can make the Triangle Scan or the
curve fit land on a neighbouring row; between two frames 33–100 ms apart the robot's own row
cannot move that far. Each found row is compared with the last accepted one: inside the gate it is
accepted; outside, it is passed on with its confidences set to 0, which the controller counts as a
bad frame (it repeats its last command, and stops after ``max_bad_frames``), and it is not
remembered. A new row that persists — ``reset_after`` consecutive frames that agree with each other
— restarts the track (after a headland turn, or when the first track was the wrong row). A track
older than ``max_age_s`` is forgotten. Where there is no track — at the start, after a gap, on re-entry
from the headland — a line starts one only when it is sure (``start_confidence``) or when
``reset_after`` consecutive lines agree; until then it is passed on with its confidences set to 0, so
that an unsure line (a weed patch, a sun-washed frame) steers nothing. Rows not found are passed on
unchanged. Single images
(``croprow detect``) never go through this; ``croprow bag detect --track`` does, as the node does.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum
from typing import ClassVar

from croprow_msgs_py.config import setting
from croprow_msgs_py.line import CropRowLine


@dataclass(frozen=True)
class TrackParams:
    """How a frame's row is gated against the last frames' (node parameters ``track.*``)."""

    # earlier names of fields: a value given by one is refused, naming the field's name now
    RENAMED: ClassVar[dict[str, str]] = {"gate_offset": "gate_offset_m", "gate_heading": "gate_heading_deg",
                                         "max_age": "max_age_s"}
    enabled: bool = setting(True, "gate each frame's row against the last frames' row: a jump gets confidence 0 "
                                  "until it persists")
    gate_offset_m: float = setting(0.15, "m the row's offset at the robot may move between frames (less than half "
                                       "a row spacing, so a jump to the neighbouring row is caught)", 0.01, 5.0)
    gate_heading_deg: float = setting(10.0, "degrees the row's heading (on the ground, else in the image) may turn "
                                        "between frames", 0.5, 90.0)
    gate_image: float = setting(0.1, "share of the image width the line's bottom end may move between frames "
                                     "(rows without a ground curve)", 0.005, 1.0)
    reset_after: int = setting(3, "consecutive frames outside the gate that agree with each other: the track "
                                  "restarts from them", 1, 100)
    max_age_s: float = setting(0.5, "seconds after which a track is forgotten (the next row found starts one)",
                             0.01, 60.0)
    start_confidence: float = setting(
        0.5, "with no track, a line at least this sure starts one; a less sure line starts one only when "
             "reset_after consecutive lines agree (until then its confidences are 0)", 0.0, 1.0)

    def __post_init__(self) -> None:
        if not (self.gate_offset_m > 0 and self.gate_heading_deg > 0 and self.gate_image > 0 and self.reset_after >= 1
                and self.max_age_s > 0 and 0.0 <= self.start_confidence <= 1.0):
            raise ValueError("track: gates and max_age_s > 0, reset_after >= 1, start_confidence within 0..1")


class Verdict(Enum):
    """What the tracker made of one frame."""

    OFF = "off"  # tracking disabled
    MISSED = "missed"  # no row in the frame: passed on
    STARTED = "started"  # no track yet (or it was too old): this row starts one
    PENDING = "pending"  # no track, and this row is too unsure to start one alone: confidences set to 0
    ACCEPTED = "accepted"  # inside the gate
    GATED = "gated"  # outside the gate: confidences set to 0
    RESET = "reset"  # outside the gate, but persistent: the track restarts from it


def _close(a: CropRowLine, b: CropRowLine, p: TrackParams) -> bool:
    """Whether ``b`` lies within the gate around ``a``."""
    if a.has_curve and b.has_curve:
        return (abs(b.row_offset_m - a.row_offset_m) <= p.gate_offset_m
                and abs(math.degrees(b.row_heading_rad - a.row_heading_rad)) <= p.gate_heading_deg)
    bottom = abs(b.lx2 / b.width - a.lx2 / a.width)
    return bottom <= p.gate_image and abs(b.theta_deg - a.theta_deg) <= p.gate_heading_deg


class RowTracker:
    """Per-video state: the last accepted row and the run of frames outside its gate."""

    def __init__(self, params: TrackParams = TrackParams()) -> None:
        self.p = params
        self.counts = {v: 0 for v in Verdict}
        self.reset()

    def reset(self) -> None:
        self._track: CropRowLine | None = None
        self._candidate: CropRowLine | None = None  # the newest of the run outside the gate
        self._run = 0

    def update(self, line: CropRowLine) -> tuple[CropRowLine, Verdict]:
        """The line to publish for this frame and what was done with it."""
        verdict = self._judge(line)
        self.counts[verdict] += 1
        if verdict in (Verdict.GATED, Verdict.PENDING):
            line = replace(line, confidence=0.0, curve_confidence=0.0, row_end_confidence=0.0)
        return line, verdict

    def _judge(self, line: CropRowLine) -> Verdict:
        if not self.p.enabled:
            return Verdict.OFF
        if not line.found:
            return Verdict.MISSED
        track = self._track
        if track is not None and abs(line.stamp - track.stamp) > self.p.max_age_s:
            self._track = track = None
        if track is None:
            if line.confidence >= self.p.start_confidence or self._persists(line):
                self._start(line)
                return Verdict.STARTED
            return Verdict.PENDING
        if _close(track, line, self.p):
            self._start(line)
            return Verdict.ACCEPTED
        if self._persists(line):
            self._start(line)
            return Verdict.RESET
        return Verdict.GATED

    def _persists(self, line: CropRowLine) -> bool:
        """Whether ``line`` ends a run of ``reset_after`` consecutive candidate lines that agree."""
        candidate = self._candidate
        fresh = candidate is not None and abs(line.stamp - candidate.stamp) <= self.p.max_age_s
        self._run = self._run + 1 if fresh and _close(candidate, line, self.p) else 1
        self._candidate = line
        return self._run >= self.p.reset_after

    def _start(self, line: CropRowLine) -> None:
        self._track, self._candidate, self._run = line, None, 0
