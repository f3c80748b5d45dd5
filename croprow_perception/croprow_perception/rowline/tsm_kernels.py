"""Compiled inner loops of the Triangle Scan and its refinement (``tsm``; numba, no ROS).

Why: what comes after the U-Net is hundreds of small array operations a frame, and numpy's cost per call
(microseconds), not the arithmetic, is what a frame pays. Each loop here is one of those written out
once, compiled on first use and cached next to this file (``cache=True``; where that folder is read-only
numba uses the user's cache); ``detector.warm_up_kernels`` compiles or loads them at the detector's
start-up, so that no frame waits for it.
The arithmetic is the numpy code's, in the same order and the same float widths (the line scan to the
bit: it works in float32 as the array code did); the refinement's sums run in another order, so a fit
may differ in its last bits. ``tests/test_fast_paths.py`` holds each loop to the numpy code it replaced.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def line_scan_sums(mask: np.ndarray, ax: float, ay: float, b: int, c: int) -> np.ndarray:
    """Mask sum along anchor (ax, ay) → (x, H−1) for each bottom x in b..c, one sample per image row
    from int(ay) down (columns rounded half to even in float32 and clipped to the image)."""
    h, w = mask.shape
    f32 = np.float32
    ax32, ay32 = f32(ax), f32(ay)
    den = f32(max(1.0, h - 1 - ay))
    out = np.zeros(c - b + 1, np.float64)
    for j in range(c - b + 1):
        px = f32(b + j)
        total = 0.0
        for r in range(int(ay), h):
            t = (f32(r) - ay32) / den
            x = int(np.rint(ax32 + (px - ax32) * t))
            total += mask[r, min(max(x, 0), w - 1)]
        out[j] = total
    return out


@njit(cache=True, nogil=True)
def refine_fit(csum: np.ndarray, csum_u: np.ndarray, top: float, bottom: float, r: int, iterations: int,
               min_rows: int) -> tuple:
    """``tsm.refine_line``'s rounds on the row sums of an (H, W) mask: (found, top, bottom)."""
    h, w1 = csum.shape
    w = w1 - 1
    cx = np.empty(h)
    wt = np.empty(h)
    ys = np.empty(h)
    for it in range(iterations):
        n = 0
        for y in range(h):
            centre = np.rint(top + (bottom - top) * y / (h - 1))
            # bounded before the integer cast: a line far outside the image must not wrap around
            centre = int(min(max(centre, -r - 1.0), w + r + 1.0))
            # the band's columns round(centre) ± r inside the image: exact integer mass and moment
            a = min(max(centre - r, 0), w1 - 1)
            e = min(max(centre + r + 1, 0), w1 - 1)
            mass = float(csum[y, e] - csum[y, a])
            if mass > 0.5:
                cx[n] = (csum_u[y, e] - csum_u[y, a]) / mass
                # each image row one vote: a row's centroid is no surer for being wider (weighted by its
                # mass, capped at 2r, the wide near rows would decide the fit; the shipped networks' scores
                # with one vote each: docs/results/perception_v2/one_vote_per_row/)
                wt[n] = 1.0
                ys[n] = y
                n += 1
        if n < min_rows:
            return False, top, bottom
        if it > 0:  # drop rows far from the previous fit (a neighbour row entering the band)
            limit = max(1.5, 0.5 * r)
            for k in range(n):
                if not abs(cx[k] - (top + (bottom - top) * ys[k] / (h - 1))) < limit:
                    wt[k] = 0.0
        sw = 0.0
        sx = 0.0
        sy = 0.0
        for k in range(n):
            sw += wt[k]
            sx += wt[k] * ys[k]
            sy += wt[k] * cx[k]
        if sw <= 0:
            return False, top, bottom
        mx, my = sx / sw, sy / sw
        sxx = 0.0
        sxy = 0.0
        for k in range(n):
            dx = ys[k] - mx
            sxx += wt[k] * (dx * dx)
            sxy += wt[k] * (dx * (cx[k] - my))
        if sxx <= 0:
            return False, top, bottom
        slope = sxy / sxx
        intercept = my - slope * mx
        top, bottom = intercept, slope * (h - 1) + intercept
    return True, top, bottom


@njit(cache=True, nogil=True)
def cumulative_row_sums(mask: np.ndarray) -> tuple:
    """Per-row cumulative sums of a 0/1 mask and of its column index, (H, W+1) int32 each."""
    h, w = mask.shape
    csum = np.zeros((h, w + 1), np.int32)
    csum_u = np.zeros((h, w + 1), np.int32)
    for i in range(h):
        a = 0
        b = 0
        for u in range(w):
            if mask[i, u]:
                a += 1
                b += u
            csum[i, u + 1] = a
            csum_u[i, u + 1] = b
    return csum, csum_u



def warm_up() -> None:
    """Compile (or load from the cache) each loop for the array types the Triangle Scan hands it."""
    i32 = np.zeros((4, 5), np.int32)
    line_scan_sums(np.zeros((4, 4), np.float32), 1.0, 0.0, 0, 3)
    refine_fit(i32, i32, 1.0, 1.0, 2, 1, 8)
    cumulative_row_sums(np.zeros((4, 4), np.bool_))
