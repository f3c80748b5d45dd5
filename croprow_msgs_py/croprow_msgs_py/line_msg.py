"""The crop-row result on a standard message: ``geometry_msgs/msg/PolygonStamped``.

Encoding (image pixels of the source frame, x right, y down; header = source image header):

* row found — three points:
  ``points[0] = (Lx1, 0, confidence)``  (top edge),
  ``points[1] = (Lx2, H-1, anchor_fallback ? 1 : 0)``  (bottom edge),
  ``points[2] = (W, H, latency_ms)``  (image size, perception latency);
* no row found — ``points[0] = points[1] = (nan, nan, 0)`` and ``points[2] = (W, H, latency_ms)``;
  any other point count is rejected.

Float32 holds pixel positions of a 4K frame to better than 0.001 px, so nothing is lost.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from geometry_msgs.msg import Point32, PolygonStamped


class LineMessageError(ValueError):
    """A PolygonStamped that does not follow the crop-row encoding."""


@dataclass(frozen=True)
class CropRowLine:
    """Typed view of a crop-row line message."""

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

    @property
    def stamp(self) -> float:
        return self.stamp_sec + self.stamp_nanosec * 1e-9

    @property
    def theta_rad(self) -> float:
        """atan((Lx2 − Lx1)/H): positive when the row's bottom end is right of its top end."""
        return math.atan((self.lx2 - self.lx1) / self.height) if self.found else math.nan

    @property
    def theta_deg(self) -> float:
        return math.degrees(self.theta_rad)

    @property
    def offset(self) -> float:
        """ΔLx2 normalised by the width: (Lx2 − image centre)/W, positive when the row is right."""
        return (self.lx2 - (self.width - 1) / 2) / self.width if self.found else math.nan

    def to_msg(self) -> PolygonStamped:
        msg = PolygonStamped()
        msg.header.stamp.sec = int(self.stamp_sec)
        msg.header.stamp.nanosec = int(self.stamp_nanosec)
        msg.header.frame_id = self.frame_id
        if self.found:
            p0 = Point32(x=float(self.lx1), y=0.0, z=float(self.confidence))
            p1 = Point32(x=float(self.lx2), y=float(self.height - 1), z=1.0 if self.anchor_fallback else 0.0)
        else:
            p0 = Point32(x=math.nan, y=math.nan, z=0.0)
            p1 = Point32(x=math.nan, y=math.nan, z=0.0)
        msg.polygon.points = [p0, p1, Point32(x=float(self.width), y=float(self.height), z=float(self.latency_ms))]
        return msg

    @classmethod
    def from_msg(cls, msg: PolygonStamped) -> "CropRowLine":
        pts = msg.polygon.points
        if len(pts) != 3:
            raise LineMessageError(f"crop-row line needs 3 points, got {len(pts)}")
        width, height = int(round(pts[2].x)), int(round(pts[2].y))
        if width <= 0 or height <= 0:
            raise LineMessageError(f"crop-row line has a bad image size {pts[2].x}x{pts[2].y}")
        found = math.isfinite(pts[0].x) and math.isfinite(pts[1].x)
        return cls(
            stamp_sec=msg.header.stamp.sec, stamp_nanosec=msg.header.stamp.nanosec,
            frame_id=msg.header.frame_id, width=width, height=height, found=found,
            lx1=pts[0].x if found else math.nan, lx2=pts[1].x if found else math.nan,
            confidence=pts[0].z if found else 0.0, anchor_fallback=found and pts[1].z > 0.5,
            latency_ms=pts[2].z,
        )

    def as_dict(self) -> dict:
        """Named fields for topic echo and logs."""
        return {
            "stamp": f"{self.stamp_sec}.{self.stamp_nanosec:09d}", "frame_id": self.frame_id, "found": self.found,
            "lx1": round(self.lx1, 2) if self.found else None, "lx2": round(self.lx2, 2) if self.found else None,
            "theta_deg": round(self.theta_deg, 3) if self.found else None,
            "offset": round(self.offset, 4) if self.found else None,
            "confidence": round(self.confidence, 3), "anchor_fallback": self.anchor_fallback,
            "width": self.width, "height": self.height, "latency_ms": round(self.latency_ms, 2),
        }
