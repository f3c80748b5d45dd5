"""The crop-row line (``line.CropRowLine``) on the wire: ``croprow_interfaces/msg/CropRowLine``, its own
message with named fields (``line_to_interface_msg`` / ``line_from_interface_msg``), or the earlier encoding
on ``geometry_msgs/msg/PolygonStamped`` (``line_to_msg`` / ``line_from_msg``). ``decode_line`` reads
either, so bags recorded with the PolygonStamped encoding still replay and detect (``upgrade_line_data``
turns their lines into the typed message).

The line topic (``names.LINE``) carries ``LINE_TYPE``: nodes and tools create its publishers and
subscriptions with ``line_message_type()``, publish ``encode_line(line)`` and read with ``decode_line``,
so that no one else names the type. croprow_interfaces is imported only when its message is made.

PolygonStamped encoding (image pixels of the source frame, x right, y down; header = source image header):

* row found — three points:
  ``points[0] = (Lx1, 0, confidence)``  (top edge),
  ``points[1] = (Lx2, H-1, anchor_fallback ? 1 : 0)``  (bottom edge),
  ``points[2] = (W, H, latency_ms)``  (image size, perception latency);
* no row found — ``points[0] = points[1] = (nan, nan, 0)`` and ``points[2] = (W, H, latency_ms)``;
* the row as a curve on the ground (optional; readers of the three points above are unaffected):
  ``points[3] = (row_offset_m, row_heading_rad, row_curvature)`` in base_link (signs: ``line.py``),
  ``points[4] = (curve_confidence, curve_near_m, curve_far_m)``,
  ``points[5] = (row_end_m, row_end_confidence, row_spacing_m)`` (NaN where not seen), and
  ``points[6:]`` = samples ``(u, v, 0)`` of the curve in image pixels, near to far (for overlays and
  viewers). Five points are a curve without point 5 (the encoding before row ends). Four points, or
  more than five when point 3 is NaN, are rejected.

Float32 holds pixel positions of a 4K frame to better than 0.001 px, so nothing is lost.
"""
from __future__ import annotations

import math

from geometry_msgs.msg import Point32, PolygonStamped

from .errors import LineMessageError
from .line import CropRowLine

__all__ = ["CropRowLine", "LineMessageError", "line_to_msg", "line_from_msg", "line_to_interface_msg",
           "line_from_interface_msg", "decode_line", "encode_line", "line_message_type", "upgrade_line_data",
           "LINE_TYPE", "POLYGON_LINE_TYPE", "LINE_TYPES"]

LINE_TYPE = "croprow_interfaces/msg/CropRowLine"  # the type of the line topic (names.LINE)
POLYGON_LINE_TYPE = "geometry_msgs/msg/PolygonStamped"  # the earlier encoding (old bags)
LINE_TYPES = (LINE_TYPE, POLYGON_LINE_TYPE)


def line_message_type() -> type:
    """The message class of ``LINE_TYPE``, for the line topic's publishers and subscriptions."""
    from croprow_interfaces.msg import CropRowLine as CropRowLineMsg

    return CropRowLineMsg


def encode_line(line: CropRowLine):
    """``line`` as the line topic's message (``LINE_TYPE``)."""
    return line_to_interface_msg(line)


def line_to_msg(line: CropRowLine) -> PolygonStamped:
    msg = PolygonStamped()
    msg.header.stamp.sec = int(line.stamp_sec)
    msg.header.stamp.nanosec = int(line.stamp_nanosec)
    msg.header.frame_id = line.frame_id
    if line.found:
        p0 = Point32(x=float(line.lx1), y=0.0, z=float(line.confidence))
        p1 = Point32(x=float(line.lx2), y=float(line.height - 1), z=1.0 if line.anchor_fallback else 0.0)
    else:
        p0 = Point32(x=math.nan, y=math.nan, z=0.0)
        p1 = Point32(x=math.nan, y=math.nan, z=0.0)
    pts = [p0, p1, Point32(x=float(line.width), y=float(line.height), z=float(line.latency_ms))]
    if line.has_curve:
        pts.append(Point32(x=float(line.row_offset_m), y=float(line.row_heading_rad), z=float(line.row_curvature)))
        pts.append(Point32(x=float(line.curve_confidence), y=float(line.curve_near_m), z=float(line.curve_far_m)))
        pts.append(Point32(x=float(line.row_end_m), y=float(line.row_end_confidence), z=float(line.row_spacing_m)))
        pts += [Point32(x=float(u), y=float(v), z=0.0) for u, v in line.curve_px]
    msg.polygon.points = pts
    return msg


def line_from_msg(msg: PolygonStamped) -> CropRowLine:
    """Decode; LineMessageError when the message does not follow the encoding (see ``problem()``
    for whether a decoded line is plausible)."""
    pts = msg.polygon.points
    if len(pts) < 3 or len(pts) == 4:
        raise LineMessageError(f"crop-row line needs 3 points (5 or more with a ground curve), got {len(pts)}")
    if not (math.isfinite(pts[2].x) and math.isfinite(pts[2].y)) or pts[2].x < 1 or pts[2].y < 1:
        raise LineMessageError(f"crop-row line has a bad image size {pts[2].x}x{pts[2].y}")
    width, height = int(round(min(pts[2].x, 1e9))), int(round(min(pts[2].y, 1e9)))
    found = math.isfinite(pts[0].x) and math.isfinite(pts[1].x)
    if not found and not (math.isnan(pts[0].x) and math.isnan(pts[1].x)):
        raise LineMessageError(f"crop-row line has one usable end point (x = {pts[0].x}, {pts[1].x}); "
                               "'no row' is NaN at both ends")
    curve = {}
    if len(pts) >= 5 and found:
        if not math.isfinite(pts[3].x):
            raise LineMessageError("crop-row line has curve points but no curve (point 3 is not finite)")
        curve = dict(row_offset_m=pts[3].x, row_heading_rad=pts[3].y, row_curvature=pts[3].z,
                     curve_confidence=pts[4].x, curve_near_m=pts[4].y, curve_far_m=pts[4].z,
                     curve_px=tuple((p.x, p.y) for p in pts[6:]))
        if len(pts) >= 6:
            curve.update(row_end_m=pts[5].x, row_end_confidence=pts[5].y if math.isfinite(pts[5].x) else 0.0,
                         row_spacing_m=pts[5].z)
    return CropRowLine(
        stamp_sec=msg.header.stamp.sec, stamp_nanosec=msg.header.stamp.nanosec,
        frame_id=msg.header.frame_id, width=width, height=height, found=found,
        lx1=pts[0].x if found else math.nan, lx2=pts[1].x if found else math.nan,
        confidence=pts[0].z if found else 0.0, anchor_fallback=found and pts[1].z > 0.5,
        latency_ms=pts[2].z, **curve,
    )


def line_to_interface_msg(line: CropRowLine):
    """``croprow_interfaces/msg/CropRowLine``: every field of ``line``, NaN where it holds none."""
    msg = line_message_type()()
    msg.header.stamp.sec = int(line.stamp_sec)
    msg.header.stamp.nanosec = int(line.stamp_nanosec)
    msg.header.frame_id = line.frame_id
    msg.image_width_px, msg.image_height_px = int(line.width), int(line.height)
    found = bool(line.found)
    msg.detected = found
    msg.confidence = float(line.confidence) if found else 0.0
    msg.x_top_px = float(line.lx1) if found else math.nan
    msg.x_bottom_px = float(line.lx2) if found else math.nan
    msg.anchor_fallback = bool(line.anchor_fallback) and found
    msg.latency_ms = float(line.latency_ms)
    c = msg.curve
    c.fitted = line.has_curve
    if c.fitted:
        c.offset_m, c.heading_rad, c.curvature_1pm = (float(line.row_offset_m), float(line.row_heading_rad),
                                                      float(line.row_curvature))
        c.confidence, c.near_m, c.far_m = (float(line.curve_confidence), float(line.curve_near_m),
                                           float(line.curve_far_m))
        c.row_spacing_m = float(line.row_spacing_m)
        c.image_u_px = [float(u) for u, _ in line.curve_px]
        c.image_v_px = [float(v) for _, v in line.curve_px]
    else:
        c.offset_m = c.heading_rad = c.curvature_1pm = c.near_m = c.far_m = c.row_spacing_m = math.nan
        c.confidence = 0.0
    end = msg.row_end
    end.seen = line.has_row_end
    end.distance_m = float(line.row_end_m) if end.seen else math.nan
    end.confidence = float(line.row_end_confidence) if end.seen else 0.0
    return msg


def line_from_interface_msg(msg) -> CropRowLine:
    """Decode ``croprow_interfaces/msg/CropRowLine``; LineMessageError when its fields contradict one
    another (see ``problem()`` for whether a decoded line is plausible)."""
    if msg.image_width_px < 1 or msg.image_height_px < 1:
        raise LineMessageError(f"crop-row line has a bad image size {msg.image_width_px}x{msg.image_height_px}")
    found = bool(msg.detected)
    c, end = msg.curve, msg.row_end
    curve = {}
    if c.fitted:
        if not found:
            raise LineMessageError("crop-row line has a fitted curve but no detected row")
        if len(c.image_u_px) != len(c.image_v_px):
            raise LineMessageError(f"crop-row curve has {len(c.image_u_px)} image u but {len(c.image_v_px)} v "
                                   "samples")
        if not math.isfinite(c.offset_m):
            raise LineMessageError("crop-row line has a fitted curve without an offset (offset_m is not finite)")
        curve = dict(row_offset_m=c.offset_m, row_heading_rad=c.heading_rad, row_curvature=c.curvature_1pm,
                     curve_confidence=c.confidence, curve_near_m=c.near_m, curve_far_m=c.far_m,
                     row_spacing_m=c.row_spacing_m, curve_px=tuple(zip(c.image_u_px, c.image_v_px)))
        if end.seen:
            curve.update(row_end_m=end.distance_m, row_end_confidence=end.confidence)
    return CropRowLine(
        stamp_sec=msg.header.stamp.sec, stamp_nanosec=msg.header.stamp.nanosec, frame_id=msg.header.frame_id,
        width=int(msg.image_width_px), height=int(msg.image_height_px), found=found,
        lx1=msg.x_top_px if found else math.nan, lx2=msg.x_bottom_px if found else math.nan,
        confidence=msg.confidence if found else 0.0, anchor_fallback=found and bool(msg.anchor_fallback),
        latency_ms=msg.latency_ms, **curve,
    )


def decode_line(msg) -> CropRowLine:
    """A crop-row line from either message type (``LINE_TYPES``): the typed message or the PolygonStamped
    encoding of older graphs and bags."""
    if isinstance(msg, PolygonStamped) or hasattr(msg, "polygon"):
        return line_from_msg(msg)
    if hasattr(msg, "curve") and hasattr(msg, "detected"):
        return line_from_interface_msg(msg)
    raise LineMessageError(f"{type(msg).__module__}.{type(msg).__name__} is not a crop-row line message "
                           f"({', '.join(LINE_TYPES)})")


def upgrade_line_data(data: bytes) -> bytes:
    """A serialized PolygonStamped line (``POLYGON_LINE_TYPE``, old bags) serialized as ``LINE_TYPE``, so that
    replays and detections of an old bag put one type on the line topic; LineMessageError when it does not
    decode."""
    from rclpy.serialization import deserialize_message, serialize_message

    try:
        old = deserialize_message(bytes(data), PolygonStamped)
    except Exception as exc:  # noqa: BLE001 — rclpy raises its own error types for bad CDR
        raise LineMessageError(f"not a serialized {POLYGON_LINE_TYPE}: {exc}") from None
    return serialize_message(encode_line(line_from_msg(old)))
