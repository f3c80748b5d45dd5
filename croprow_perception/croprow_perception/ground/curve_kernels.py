"""Compiled inner loops of the ground curve's fit (``curve``; numba, no ROS).

Why: after the U-Net the fit is hundreds of small array operations a frame, and numpy's cost per call
(microseconds), not the arithmetic, is what a frame pays. Each loop here is one of those written out
once, compiled on first use and cached next to this file (``cache=True``; where that folder is read-only
numba uses the user's cache); ``detector.warm_up_kernels`` compiles or loads them at the detector's
start-up, so that no frame waits for it.
The arithmetic is the numpy code's, in the same order and the same float widths; sums run in another
order, so a fit may differ in its last bits (250 test masks × 4 settings: 3.4e-11 relative at most, the
same lines, curves, ends and spacings). ``tests/test_fast_paths.py`` holds each loop to the numpy code it
replaced.
"""
from __future__ import annotations

import numpy as np
from numba import njit

_INT_MIN = -(2 ** 63)


@njit(cache=True, nogil=True)
def _column(v: float) -> int:
    """floor(v) as an integer, with numpy's ``astype(intp)`` answer (INT_MIN on x86) where it has no
    integer (NaN, ±inf, beyond int64) — which the clip to the image then turns into column 0."""
    if not abs(v) < 9.2e18:
        return _INT_MIN
    return int(np.floor(v))


@njit(cache=True, nogil=True)
def _band_bounds(c: float, h: float, w1: int) -> tuple:
    """Cumulative-sum indices [lo, hi) of the columns floor(c − h) … floor(c + h), clipped to the image."""
    return min(max(_column(c - h), 0), w1 - 1), min(max(_column(c + h) + 1, 0), w1 - 1)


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
            lo, hi = _band_bounds(centres[k, i], half[i], w1)
            out[k, i] = csum[i, hi] - csum[i, lo]
    return out


@njit(cache=True, nogil=True)
def sharpest_profile(x: np.ndarray, y: np.ndarray, tans: np.ndarray, coss: np.ndarray, half_range: float,
                     step: float, n_bins: int) -> tuple:
    """Of the directions (tan, cos), the one across which the points' histogram is sharpest (largest
    sum of squared counts; the first on a tie): (its index, that histogram of the points' signed
    distances from the line through the origin, ``n_bins`` bins of ``step`` m over ±``half_range``)."""
    best, best_k = -1.0, 0
    out = np.zeros(n_bins)
    h = np.empty(n_bins)
    for a in range(tans.size):
        h[:] = 0.0
        t, c = tans[a], coss[a]
        for i in range(x.size):
            d = (y[i] - x[i] * t) * c
            d += half_range
            d /= step
            if d >= 0.0 and d < n_bins:
                h[int(d)] += 1.0
        sharp = 0.0
        for j in range(n_bins):
            sharp += h[j] * h[j]  # integers: exact in any order
        if sharp > best:
            best, best_k = sharp, a
            out[:] = h
    return best_k, out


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
def band_cover(csum: np.ndarray, cx: float, y: np.ndarray, s: np.ndarray, shifts: np.ndarray, half: np.ndarray,
               width: int) -> np.ndarray:
    """For each lateral shift: the mean share of a band (``half`` columns either side) around the
    curve ``y`` + shift that row pixels cover, over the image rows where the band's centre lies in
    the picture (row i: ground y → column ``cx − y / s[i]``; 0 where it lies in none)."""
    n = y.size
    w1 = csum.shape[1]
    out = np.zeros(shifts.size)
    for k in range(shifts.size):
        total = 0.0
        count = 0
        for i in range(n):
            c = cx - (y[i] + shifts[k]) / s[i]
            if c >= 0 and c <= width - 1:
                lo, hi = _band_bounds(c, half[i], w1)
                total += min((csum[i, hi] - csum[i, lo]) / (2 * half[i] + 1), 1.0)
                count += 1
        out[k] = total / max(count, 1)
    return out


@njit(cache=True, nogil=True)
def fit_moments(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The weighted moments Σ w·pᵢ·pⱼ of p = (1, x, x²/2, y), 4 × 4, for the curve's normal equations."""
    g = np.zeros((4, 4))
    for k in range(x.size):
        p1, p2, p3 = x[k], 0.5 * (x[k] * x[k]), y[k]
        wk = w[k]
        g[0, 0] += wk
        g[0, 1] += wk * p1
        g[0, 2] += wk * p2
        g[0, 3] += wk * p3
        g[1, 1] += wk * p1 * p1
        g[1, 2] += wk * p1 * p2
        g[1, 3] += wk * p1 * p3
        g[2, 2] += wk * p2 * p2
        g[2, 3] += wk * p2 * p3
        g[3, 3] += wk * p3 * p3
    for i in range(4):
        for j in range(i):
            g[i, j] = g[j, i]
    return g


@njit(cache=True, nogil=True)
def rotated_curve_y(a: float, b: float, c: float, rot: float, gx: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """y at base_link x = ``gx`` of the curve y'(x') = a + b·x' + c·x'²/2 of a frame turned by ``rot``,
    from its samples at x' = ``xs`` turned back into base_link (sorted by x) and interpolated."""
    cs, sn = np.cos(-rot), np.sin(-rot)
    yc = a + b * xs + 0.5 * c * xs * xs
    x0 = xs * cs + yc * sn
    y0 = -xs * sn + yc * cs
    order = np.argsort(x0)
    return np.interp(gx, x0[order], y0[order])


@njit(cache=True, nogil=True)
def band_centroids(csum: np.ndarray, csum_u: np.ndarray, centre_u: np.ndarray, half: np.ndarray) -> tuple:
    """Per image row: the row pixels in the band floor(c − h) … floor(c + h) (clipped to the image)
    and their mean column (NaN where there are none), from ``tsm.row_sums``' cumulative sums."""
    n = centre_u.size
    w1 = csum.shape[1]
    mass = np.empty(n, np.int64)
    cu = np.empty(n)
    for i in range(n):
        lo, hi = _band_bounds(centre_u[i], half[i], w1)
        m = csum[i, hi] - csum[i, lo]
        mass[i] = m
        cu[i] = (csum_u[i, hi] - csum_u[i, lo]) / m if m != 0 else np.nan
    return mass, cu


@njit(cache=True, nogil=True)
def band_points(csum: np.ndarray, csum_u: np.ndarray, centre_u: np.ndarray, s: np.ndarray, gx: np.ndarray,
                keep: np.ndarray, cx: float, band: float, reach: float, min_mass: float, cos_r: float,
                sin_r: float) -> tuple:
    """One round of the ground curve's fit in one pass (each was ≈ 25 numpy calls): per image row the
    row pixels in the band of ``band`` m around column ``centre_u`` (``band_centroids``), the rows that
    count (more than ``min_mass`` pixels, kept, ground x ≤ ``reach``), and for those: their index, the
    ground point (x, y), the point in the fit's frame turned by rot (``cos_r``, ``sin_r``: x·c + y·s,
    −x·s + y·c) and its weight min(pixels, band width in pixels) · s[0] / s (far rows, coarser, weigh less)."""
    n = centre_u.size
    w1 = csum.shape[1]
    idx = np.empty(n, np.int64)
    mass = np.empty(n, np.int64)
    column_sum = np.empty(n, np.int64)
    m = 0
    for i in range(n):
        lo, hi = _band_bounds(centre_u[i], band / s[i], w1)
        mass[i] = csum[i, hi] - csum[i, lo]
        column_sum[i] = csum_u[i, hi] - csum_u[i, lo]
        if mass[i] > min_mass and keep[i] and gx[i] <= reach:
            idx[m] = i
            m += 1
    idx = idx[:m]
    x, y = np.empty(m), np.empty(m)
    xt, yt, w = np.empty(m), np.empty(m), np.empty(m)
    for j in range(m):
        i = idx[j]
        x[j] = gx[i]
        y[j] = (cx - column_sum[i] / mass[i]) * s[i]
        xt[j] = x[j] * cos_r + y[j] * sin_r
        yt[j] = -x[j] * sin_r + y[j] * cos_r
        w[j] = min(np.float64(mass[i]), 2 * (band / s[i])) * (s[0] / s[i])
    return idx, x, y, xt, yt, w


@njit(cache=True, nogil=True)
def curve_residuals(x: np.ndarray, y: np.ndarray, a: float, b: float, c: float) -> np.ndarray:
    """|y − (a + b·x + c·x²/2)| in numpy's order of operations (the same bits)."""
    half_c = 0.5 * c
    out = np.empty(x.size)
    for k in range(x.size):
        out[k] = abs(y[k] - ((a + b * x[k]) + half_c * (x[k] * x[k])))
    return out



def warm_up() -> None:
    """Compile (or load from the cache) each loop for the array types the curve's fit hands it — some run
    only on rare frames (the parallel-row search when the ground seed finds nothing)."""
    f64, i32 = np.zeros(4), np.zeros((4, 5), np.int32)
    band_range_sums(i32, np.zeros((2, 4)), f64)
    sharpest_profile(f64, f64, f64, f64, 1.0, 0.5, 4)
    ground_points(np.zeros((4, 4), np.bool_), f64, f64, 1.0, 1.0)
    band_cover(i32, 1.0, f64, f64 + 1.0, f64, f64, 4)
    fit_moments(f64, f64, f64)
    rotated_curve_y(0.0, 0.0, 0.0, 0.1, f64, np.arange(4.0))
    band_centroids(i32, i32, f64, f64)
    band_points(i32, i32, f64, f64 + 1.0, f64, np.ones(4, np.bool_), 1.0, 0.1, 1.0, 0.5, 1.0, 0.0)
    curve_residuals(f64, f64, 0.0, 0.0, 0.0)
