"""Debug overlay: row mask, TSM regions and the detected line drawn on the frame."""
from __future__ import annotations

import math

import cv2
import numpy as np

from .tsm import RowLine, TSMParams


def draw_detection(rgb: np.ndarray, det, params: TSMParams = TSMParams()) -> np.ndarray:
    """The overlay of one ``Detection``: its mask, line, ground curve and the errors at the robot."""
    out = draw_overlay(rgb, det.prob, det.line, params, curve_px=det.curve_px, ground=det.ground)
    if det.row_end is not None and det.row_end_px is not None:
        draw_row_end(out, det.row_end_px, f"row end {det.row_end.distance:.2f} m ({det.row_end.confidence:.2f})")
    return out


def draw_row_end(out: np.ndarray, end_px: tuple, text: str) -> None:
    """A bar across the row where its plants end (orange), labelled, in place."""
    u, v, half = end_px
    t = max(1, int(round(out.shape[1] / 400)))
    a, b = (int(round(u - half)), int(round(v))), (int(round(u + half)), int(round(v)))
    cv2.line(out, a, b, (255, 140, 0), 3 * t, cv2.LINE_AA)
    org = (b[0] + 4 * t, max(12, b[1] - 4 * t))
    scale = max(0.4, out.shape[1] / 1400)
    cv2.putText(out, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3 * t, cv2.LINE_AA)
    cv2.putText(out, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 140, 0), t, cv2.LINE_AA)


def draw_overlay(rgb: np.ndarray, prob: np.ndarray | None, line: RowLine | None,
                 params: TSMParams = TSMParams(), truth: RowLine | None = None, curve_px=(), ground=None
                 ) -> np.ndarray:
    """An RGB image: mask tinted green, anchor strip and B–C triangle, line red (truth blue), the
    row's ground curve magenta with its errors at the robot (``ground``: a GroundRow)."""
    h, w = rgb.shape[:2]
    out = rgb.copy()
    if prob is not None:
        m = cv2.resize(prob, (w, h), interpolation=cv2.INTER_LINEAR) > params.mask_threshold
        out[m] = (0.45 * out[m] + 0.55 * np.array([40, 255, 40])).astype(np.uint8)
    strip = int(params.strip_scale * h)
    cv2.rectangle(out, (0, 0), (w - 1, strip), (255, 80, 80), 1)
    b, c = int(params.begin * (w - 1)), int(params.cease * (w - 1))
    t = max(1, int(round(w / 400)))
    if line is not None:
        ax = int(round(line.x_at(line.anchor_y)))
        ay = int(round(line.anchor_y))
        tri = np.array([[ax, ay], [b, h - 1], [c, h - 1]], np.int32)
        cv2.polylines(out, [tri], True, (255, 255, 0), t)
        cv2.line(out, (int(round(line.lx1)), 0), (int(round(line.lx2)), h - 1), (255, 0, 0), 2 * t)
        label = f"theta {line.theta_deg:+.1f} deg  Lx2 {line.lx2:.0f}px  conf {line.confidence:.2f}"
        if line.anchor_fallback:
            label += "  preset anchor"
    else:
        label = "no row found"
    if len(curve_px) >= 2:
        pts = np.round(np.array(curve_px) * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [pts], False, (255, 0, 255), 2 * t, cv2.LINE_AA, shift=4)
    if truth is not None:
        cv2.line(out, (int(round(truth.lx1)), 0), (int(round(truth.lx2)), h - 1), (0, 120, 255), t)
    scale = max(0.4, w / 1200)
    texts = [label]
    if ground is not None and line is not None:
        texts.insert(0, f"row {100 * ground.offset:+.1f} cm  {math.degrees(ground.heading):+.1f} deg  "
                        f"k {ground.curvature:+.3f}/m  conf {ground.confidence:.2f}")
    for i, text in enumerate(reversed(texts)):
        y = h - 10 - i * int(28 * scale + 6)
        cv2.putText(out, text, (6, y), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3 * t, cv2.LINE_AA)
        cv2.putText(out, text, (6, y), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), t, cv2.LINE_AA)
    return out
