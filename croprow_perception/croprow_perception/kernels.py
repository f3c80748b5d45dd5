"""Compiled inner loops of the Triangle Scan and the ground curve (numba; no ROS).

What is left after the U-Net is hundreds of small array operations a frame, and on these CPUs
numpy's cost per call (2–10 µs), not the arithmetic, is what a frame pays: ≈ 895 calls, 2.3 ms on
the AMD EPYC host (session 10). Each kernel here is one of those loops written out once, compiled
on first use and cached next to this file (``cache=True``: a fresh checkout compiles them once, in
≈ 5 s; every later process loads them in milliseconds). The arithmetic is the numpy code's, in the
same order and the same float widths, so the answers are the same (the Triangle Scan's line scan to
the bit: it works in float32 as the array code did).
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


_INT_MIN = -(2 ** 63)


@njit(cache=True, nogil=True)
def _column(v: float) -> int:
    """floor(v) as an integer, with numpy's ``astype(intp)`` answer (INT_MIN on x86) where it has no
    integer (NaN, ±inf, beyond int64) — which the clip to the image then turns into column 0."""
    if not abs(v) < 9.2e18:
        return _INT_MIN
    return int(np.floor(v))


@njit(cache=True, nogil=True)
def band_range_sums(csum: np.ndarray, centres: np.ndarray, half: np.ndarray) -> np.ndarray:
    """For per-row cumulative sums ``csum`` (N, W+1), band centres (K, N) and half-widths (N,) in
    columns: the sum over the columns floor(c − h) … floor(c + h) (clipped to the image) of each
    candidate and row, (K, N) int64."""
    k_n, n = centres.shape
    w1 = csum.shape[1]
    out = np.empty((k_n, n), np.int64)
    for k in range(k_n):
        for i in range(n):
            c, h = centres[k, i], half[i]
            lo = min(max(_column(c - h), 0), w1 - 1)
            hi = min(max(_column(c + h) + 1, 0), w1 - 1)
            out[k, i] = csum[i, hi] - csum[i, lo]
    return out


@njit(cache=True, nogil=True)
def seed_profiles(x: np.ndarray, y: np.ndarray, tans: np.ndarray, coss: np.ndarray, half_range: float,
                  step: float, n_bins: int) -> np.ndarray:
    """For each direction (tan, cos): the histogram (``n_bins`` bins of ``step`` m over ±``half_range``)
    of the points' signed distances from the line through the origin; points outside are dropped."""
    out = np.zeros((tans.size, n_bins))
    for a in range(tans.size):
        t, c = tans[a], coss[a]
        for i in range(x.size):
            d = (y[i] - x[i] * t) * c
            d += half_range
            d /= step
            if d >= 0.0 and d < n_bins:
                out[a, int(d)] += 1.0
    return out


@njit(cache=True, nogil=True)
def ground_points(mask: np.ndarray, gx: np.ndarray, s: np.ndarray, cx: float, reach: float) -> tuple:
    """(x, y) on the ground of the mask pixels in the image rows whose ground x is ≤ ``reach``
    (row i at ground x ``gx[i]``, ``s[i]`` m per pixel, column ``cx`` straight ahead)."""
    n = 0
    for i in range(gx.size):
        if gx[i] <= reach:
            for u in range(mask.shape[1]):
                n += mask[i, u]
    x = np.empty(n)
    y = np.empty(n)
    k = 0
    for i in range(gx.size):
        if gx[i] <= reach:
            for u in range(mask.shape[1]):
                if mask[i, u]:
                    x[k] = gx[i]
                    y[k] = (cx - u) * s[i]
                    k += 1
    return x, y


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
            centre = int(min(max(centre, -r - 1.0), w + r + 1.0))
            a = min(max(centre - r, 0), w1 - 1)
            e = min(max(centre + r + 1, 0), w1 - 1)
            mass = float(csum[y, e] - csum[y, a])
            if mass > 0.5:
                cx[n] = (csum_u[y, e] - csum_u[y, a]) / mass
                wt[n] = min(mass, 2.0 * r)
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
