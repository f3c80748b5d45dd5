"""What perception does with each frame of a video after the network's input is made: the row found with
what earlier frames left (scan window, remembered row points), gated by the row tracker; no ROS.

The perception node runs one ``RowStream`` on its camera topic; ``croprow_bringup.fastloop`` runs the same on
the simulator's frames in one process, so that both drive with the same per-frame code.
"""
from __future__ import annotations

import time

from croprow_msgs_py.line import CropRowLine

from ..detector import CropRowDetector, Detection
from ..ground.curve import CurveParams, RowMemory
from .tracking import RowTracker, TrackParams, Verdict
from .tsm import ScanWindow, WindowParams

MEMORY_MIN_CONFIDENCE = 0.5  # only confident fits leave their points for later frames


class RowStream:
    """Per-video state around a detector: scan window, row tracker and row memory."""

    def __init__(self, detector: CropRowDetector, curve: CurveParams = CurveParams(),
                 window: WindowParams = WindowParams(), track: TrackParams = TrackParams()) -> None:
        self.detector = detector
        self.memory = RowMemory(curve.memory_m)
        self.window = ScanWindow(window)
        self.tracker = RowTracker(track)

    def reset(self) -> None:
        self.memory.reset()
        self.window.reset()
        self.tracker.reset()

    def step(self, x, size: tuple[int, int], pose: tuple[float, float, float, float] | None, stamp_sec: int,
             stamp_nanosec: int, frame_id: str, started: float | None = None
             ) -> tuple[Detection, CropRowLine, Verdict]:
        """The line of one prepared frame (``detector.prepare``) of camera size ``size``; ``pose`` = odometry
        (x, y, yaw, odometer) at the frame's stamp, or None (remembered points are then forgotten);
        ``started``: perf_counter when the frame's decoding began (its latency is counted from there)."""
        if pose is None:
            self.memory.reset()  # without odometry remembered points cannot be moved
        remembered = self.memory.points_in(pose) if pose is not None else None
        det = self.detector.find(x, size, remembered, self.window.params_for(self.detector.tsm))
        if started is not None:
            det.latency_ms = (time.perf_counter() - started) * 1000
        line, verdict = self.tracker.update(det.to_line(stamp_sec, stamp_nanosec, frame_id))
        if verdict not in (Verdict.GATED, Verdict.PENDING):  # an ungated row alone guides the window and the memory
            self.window.update(det.line)
            if pose is not None and det.ground is not None and det.ground.confidence >= MEMORY_MIN_CONFIDENCE:
                self.memory.add(pose, det.ground.inliers)
        return det, line, verdict

