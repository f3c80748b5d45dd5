"""The crop-row line: one model for every part of croprow (no ROS import).

Image pixels of the source frame, x right, y down. ``lx1`` is the row's x at the top edge (y = 0),
``lx2`` at the bottom edge (y = H − 1).

Sign convention (REP-103: x forward, y left, counter-clockwise positive), used everywhere:

* ``theta`` = atan((Lx2 − Lx1)/H): positive when the row's far end lies left of its near end,
  i.e. the row turns away to the left of the robot's heading, so the robot should turn left;
* ``offset`` = ((W − 1)/2 − Lx2)/W: the bottom point's distance from the image centre as a
  fraction of the width, positive when the row is left of the robot, so the robot should turn left.

Both errors positive → ω > 0 (turn left). The same holds on the ground, in base_link, when perception
has fitted the row as a curve: ``row_offset_m`` > 0 when the row is left of the robot centre,
``row_heading_rad`` > 0 when the row's tangent turns left of the robot's heading, ``row_curvature``
> 0 when the row bends left. ``record()`` is the one flat format that ``croprow detect``,
``croprow bag detect`` and ``croprow topic echo`` print.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

# Plausibility limits for lines coming over the graph (anyone may publish on /croprow/line).
MAX_IMAGE_SIDE = 16384  # px; a 16K frame is far beyond any camera croprow is run with
LINE_MARGIN = 1.0  # a row end may lie this many image widths outside the frame (steep rows)
STALE_AFTER_S = 0.5  # a line whose image is older than this is stale (the controller's default stale_timeout_s)

RECORD_FIELDS = ("stamp", "frame_id", "width", "height", "found", "lx1", "lx2", "theta_deg", "offset",
                 "confidence", "anchor_fallback", "latency_ms", "row_offset_m", "row_heading_deg", "row_curvature",
                 "curve_confidence", "curve_near_m", "curve_far_m", "row_end_m", "row_end_confidence",
                 "row_spacing_m")
MAX_ROW_OFFSET_M = 5.0  # a fitted row farther than this from the robot is not its row
MAX_ROW_CURVATURE = 10.0  # 1/m
MAX_ROW_END_M = 100.0  # m; no camera sees a row's end farther away


@dataclass(frozen=True)
class CropRowLine:
    """The central crop row of one camera frame (or that no row was found in it)."""

    stamp_sec: int
    stamp_nanosec: int
    frame_id: str
    width: int
    height: int
    found: bool
    lx1: float = math.nan
    lx2: float = math.nan
    confidence: float = 0.0
    anchor_fallback: bool = False
    latency_ms: float = 0.0
    # the row as a curve on the ground (NaN when perception did not fit one)
    row_offset_m: float = math.nan
    row_heading_rad: float = math.nan
    row_curvature: float = math.nan
    curve_confidence: float = 0.0
    curve_near_m: float = math.nan  # ground range the curve was fitted over
    curve_far_m: float = math.nan
    curve_px: tuple = ()  # ((u, v), …) samples of the curve in image pixels, near to far
    row_end_m: float = math.nan  # m ahead of base_link where the row's plants end (NaN: not in sight)
    row_end_confidence: float = 0.0
    row_spacing_m: float = math.nan  # m to the neighbouring rows (NaN: not measured)

    @property
    def has_row_end(self) -> bool:
        return self.has_curve and math.isfinite(self.row_end_m)

    @property
    def has_curve(self) -> bool:
        return self.found and math.isfinite(self.row_offset_m)

    @property
    def stamp(self) -> float:
        return self.stamp_sec + self.stamp_nanosec * 1e-9

    @property
    def theta_rad(self) -> float:
        """atan((Lx2 − Lx1)/H): positive when the row's far end is left of its near end (turn left)."""
        return math.atan((self.lx2 - self.lx1) / self.height) if self.found else math.nan

    @property
    def theta_deg(self) -> float:
        return math.degrees(self.theta_rad)

    @property
    def offset(self) -> float:
        """((W − 1)/2 − Lx2)/W: positive when the row's bottom point is left of the centre (turn left)."""
        return ((self.width - 1) / 2 - self.lx2) / self.width if self.found else math.nan

    def ground_points(self, length: float = 6.0, n: int = 25) -> list[tuple[float, float]]:
        """The fitted row in base_link (x forward, y left), from its point nearest the robot centre
        ``length`` m along it: an arc of ``row_curvature`` leaving that point at ``row_heading_rad``.
        Empty without a curve."""
        if not self.has_curve:
            return []
        h, k = self.row_heading_rad, self.row_curvature
        x0, y0 = -self.row_offset_m * math.sin(h), self.row_offset_m * math.cos(h)
        out = []
        for i in range(n):
            s = length * i / (n - 1)
            if abs(k) < 1e-9:
                dx, dy = s * math.cos(h), s * math.sin(h)
            else:
                dx, dy = (math.sin(h + k * s) - math.sin(h)) / k, (math.cos(h) - math.cos(h + k * s)) / k
            out.append((x0 + dx, y0 + dy))
        return out

    def problem(self) -> str | None:
        """Why this line is not plausible (None when it is): checked before anything acts on it."""
        if not (0 < self.width <= MAX_IMAGE_SIDE and 0 < self.height <= MAX_IMAGE_SIDE):
            return f"implausible image size {self.width}x{self.height}"
        if not math.isfinite(self.latency_ms) or self.latency_ms < 0:
            return f"implausible latency {self.latency_ms!r} ms"
        if not self.found:
            return None
        if not (math.isfinite(self.lx1) and math.isfinite(self.lx2)):
            return f"row end points are not finite (lx1={self.lx1!r}, lx2={self.lx2!r})"
        if not (math.isfinite(self.confidence) and 0.0 <= self.confidence <= 1.0):
            return f"confidence {self.confidence!r} is outside 0..1"
        lo, hi = -LINE_MARGIN * self.width, (1 + LINE_MARGIN) * self.width
        if not (lo <= self.lx1 <= hi and lo <= self.lx2 <= hi):
            return (f"row end points lx1={self.lx1:.6g}, lx2={self.lx2:.6g} lie far outside "
                    f"the {self.width} px wide image")
        if self.has_curve:
            ground = (self.row_offset_m, self.row_heading_rad, self.row_curvature, self.curve_confidence)
            if not all(math.isfinite(v) for v in ground):
                return f"row curve values are not finite {ground}"
            if abs(self.row_offset_m) > MAX_ROW_OFFSET_M or abs(self.row_heading_rad) > math.pi / 2 \
                    or abs(self.row_curvature) > MAX_ROW_CURVATURE or not 0 <= self.curve_confidence <= 1:
                return f"row curve values are implausible {ground}"
            end, conf, spacing = self.row_end_m, self.row_end_confidence, self.row_spacing_m
            if not (math.isnan(end) or 0 <= end <= MAX_ROW_END_M) or not 0 <= conf <= 1:
                return f"row end {end!r} m (confidence {conf!r}) is implausible"
            if not (math.isnan(spacing) or 0 < spacing <= MAX_ROW_OFFSET_M):
                return f"row spacing {spacing!r} m is implausible"
        return None

    def record(self) -> dict:
        """The flat, JSON-ready record of this line (keys: RECORD_FIELDS; null where not found).

        ``stamp`` is "sec.nanosec", or null for an unstamped line (a single image file).
        """
        found = self.found
        stamped = self.stamp_sec or self.stamp_nanosec or self.frame_id
        return {
            "stamp": f"{self.stamp_sec}.{self.stamp_nanosec:09d}" if stamped else None,
            "frame_id": self.frame_id or None, "width": self.width, "height": self.height, "found": found,
            "lx1": round(self.lx1, 3) if found else None, "lx2": round(self.lx2, 3) if found else None,
            "theta_deg": round(self.theta_deg, 4) if found else None,
            "offset": round(self.offset, 5) if found else None,
            "confidence": round(self.confidence, 4) if found else 0.0,
            "anchor_fallback": self.anchor_fallback if found else None,
            "latency_ms": round(self.latency_ms, 3),
            "row_offset_m": round(self.row_offset_m, 4) if self.has_curve else None,
            "row_heading_deg": round(math.degrees(self.row_heading_rad), 3) if self.has_curve else None,
            "row_curvature": round(self.row_curvature, 5) if self.has_curve else None,
            "curve_confidence": round(self.curve_confidence, 4) if self.has_curve else 0.0,
            "curve_near_m": round(self.curve_near_m, 3) if self.has_curve else None,
            "curve_far_m": round(self.curve_far_m, 3) if self.has_curve else None,
            "row_end_m": round(self.row_end_m, 3) if self.has_row_end else None,
            "row_end_confidence": round(self.row_end_confidence, 3) if self.has_row_end else 0.0,
            "row_spacing_m": round(self.row_spacing_m, 3) if self.has_curve and math.isfinite(self.row_spacing_m)
            else None,
        }
