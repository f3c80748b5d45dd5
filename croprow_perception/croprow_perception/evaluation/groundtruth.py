"""Central-row ground truth derived from CRDLD label masks (white row lines on black)."""
from __future__ import annotations

import cv2
import numpy as np

from ..rowline.tsm import RowLine


def _fit_x_of_y(ys: np.ndarray, xs: np.ndarray, tol: float) -> tuple[float, float]:
    """Robust x = a·y + b: fit on the lower half, then refit on pixels near that line, twice."""
    lower = ys >= np.median(ys)
    a, b = np.polyfit(ys[lower], xs[lower], 1) if np.ptp(ys[lower]) > 2 else np.polyfit(ys, xs, 1)
    for _ in range(2):
        near = np.abs(xs - (a * ys + b)) < tol
        if near.sum() < 10:
            break
        a, b = np.polyfit(ys[near], xs[near], 1)
    return float(a), float(b)


def central_row_from_label(label: np.ndarray, min_pixels: int = 20, top_cut: float = 0.3) -> RowLine | None:
    """The labelled row whose lower end is nearest the bottom centre, as a line in label pixels.

    Rows converge towards the horizon and touch there, so rows are told apart below ``top_cut``·H;
    the chosen row is then fitted to every label pixel close to it over the whole height.
    """
    full = (label > 0).astype(np.uint8)
    h, w = full.shape
    mask = full.copy()
    mask[: int(top_cut * h)] = 0
    n, cc, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    best = None
    for i in range(1, n):
        if stats[i, cv2.CC_STAT_AREA] < min_pixels:
            continue
        ys, xs = np.nonzero(cc == i)
        y_low = ys.max()
        x_low = xs[ys == y_low].mean()
        dist = np.hypot(x_low - (w - 1) / 2, (h - 1 - y_low))
        if best is None or dist < best[0]:
            best = (dist, ys.astype(np.float64), xs.astype(np.float64))
    if best is None:
        return None
    _, ys, xs = best
    tol = max(2.0, 0.012 * w)
    a, b = _fit_x_of_y(ys, xs, tol)
    fy, fx = np.nonzero(full)
    near = np.abs(fx - (a * fy + b)) < tol
    if near.sum() > ys.size:
        a, b = _fit_x_of_y(fy[near].astype(np.float64), fx[near].astype(np.float64), tol)
    return RowLine(lx1=b, lx2=a * (h - 1) + b, width=w, height=h, confidence=1.0, anchor_fallback=False)
