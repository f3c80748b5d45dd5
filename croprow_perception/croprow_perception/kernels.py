"""Compiled inner loops of the Triangle Scan and the ground curve, and the network's input (numba; no ROS).

Why: what comes after the U-Net is hundreds of small array operations a frame, and numpy's cost per
call (microseconds), not the arithmetic, is what a frame pays. Each kernel here is one of those loops
written out once, compiled on first use and cached next to this file (``cache=True``; where that folder
is read-only numba uses the user's cache): a fresh checkout compiles them once, which ``CropRowDetector``
pays at start-up, not on the first frame; a later process loads them from the cache. The arithmetic is
the numpy code's, in the same order and the same float widths (the Triangle Scan's line scan to the
bit: it works in float32 as the array code did); sums run in another order, so a fit may differ in
its last bits (250 test masks × 4 settings: 3.4e-11 relative at most, the same lines, curves, ends
and spacings). The input's area resize is OpenCV's own algorithm, bit for bit.
``tests/test_fast_paths.py`` holds each kernel to the numpy (or OpenCV) code it replaced.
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


@njit(cache=True, nogil=True)
def _area_table(src: int, dst: int):
    """OpenCV's ``computeResizeAreaTab`` for one axis (a reduction, ``src`` ≥ ``dst``): for each
    contribution the destination and source index and its weight (float32, as OpenCV stores it)."""
    scale = src / dst
    n_max = dst * (int(np.ceil(scale)) + 2)
    di = np.empty(n_max, np.int64)
    si = np.empty(n_max, np.int64)
    alpha = np.empty(n_max, np.float32)
    k = 0
    for d in range(dst):
        f1 = d * scale
        f2 = f1 + scale
        cell = min(scale, src - f1)
        s1 = int(np.ceil(f1))
        s2 = min(int(np.floor(f2)), src - 1)
        s1 = min(s1, s2)
        if s1 - f1 > 1e-3:
            di[k], si[k], alpha[k] = d, s1 - 1, np.float32((s1 - f1) / cell)
            k += 1
        for s in range(s1, s2):
            di[k], si[k], alpha[k] = d, s, np.float32(1.0 / cell)
            k += 1
        if f2 - s2 > 1e-3:
            di[k], si[k], alpha[k] = d, s2, np.float32(min(min(f2 - s2, 1.0), cell) / cell)
            k += 1
    return di[:k], si[:k], alpha[:k]


@njit(cache=True, nogil=True)
def _dense_area_table(src: int, dst: int) -> tuple:
    """``_area_table`` for the columns as an (dst, K) table — each output column's source offsets in an
    interleaved RGB row and their weights, in OpenCV's order, padded to the longest with weight 0 (a sum
    plus 0·x is the same sum, bit for bit): a loop of fixed length instead of a variable one per column."""
    xd, xs, xa = _area_table(src, dst)
    first = np.searchsorted(xd, np.arange(dst + 1))
    k_max = 0
    for d in range(dst):
        k_max = max(k_max, first[d + 1] - first[d])
    offset = np.empty((dst, k_max), np.int64)
    weight = np.zeros((dst, k_max), np.float32)
    for d in range(dst):
        n = first[d + 1] - first[d]
        for j in range(k_max):
            offset[d, j] = 3 * xs[first[d] + min(j, n - 1)]
            if j < n:
                weight[d, j] = xa[first[d] + j]
    return offset, weight


@njit(cache=True, nogil=True)
def area_resize(rgb: np.ndarray, out_w: int, out_h: int) -> np.ndarray:
    """``cv2.resize(rgb, (out_w, out_h), interpolation=cv2.INTER_AREA)`` of an (H, W, 3) uint8 image for
    a reduction in both axes by a factor that is not an integer in both (OpenCV's general area
    algorithm: its weight tables, float32 sums in its order, rounded half to even to uint8), as float32
    pixel values (out_h, out_w, 3), bit for bit — what ``normalise`` makes the network's input of.

    Each source row is converted to float32 once and the columns' sums run over a padded table of fixed
    length: a shorter inner loop for the same numbers."""
    h, w, _ = rgb.shape
    offset, weight = _dense_area_table(w, out_w)
    k_max = offset.shape[1]
    yd, ys, ya = _area_table(h, out_h)
    flat = rgb.reshape(h, w * 3)
    src = np.empty(w * 3, np.float32)
    row = np.empty(out_w * 3, np.float32)
    acc = np.zeros(out_w * 3, np.float32)
    out = np.empty((out_h, out_w * 3), np.float32)
    prev_dy, prev_sy = -1, -1
    for j in range(yd.size):
        dy, sy, beta = yd[j], ys[j], ya[j]
        if sy != prev_sy:  # a source row shared by two output rows is summed once (the same sums)
            prev_sy = sy
            for i in range(w * 3):
                src[i] = flat[sy, i]
            for d in range(out_w):
                r = g = b = np.float32(0)
                for k in range(k_max):
                    a, s = weight[d, k], offset[d, k]
                    r += src[s] * a
                    g += src[s + 1] * a
                    b += src[s + 2] * a
                row[3 * d], row[3 * d + 1], row[3 * d + 2] = r, g, b
        if dy != prev_dy:
            if prev_dy >= 0:
                _round_row(acc, out[prev_dy])
            prev_dy = dy
            for i in range(acc.size):
                acc[i] = beta * row[i]
        else:
            for i in range(acc.size):
                acc[i] += beta * row[i]
    _round_row(acc, out[prev_dy])
    return out.reshape(out_h, out_w, 3)


@njit(cache=True, nogil=True)
def _round_row(acc: np.ndarray, out: np.ndarray) -> None:
    """One finished row of area sums → uint8 as OpenCV rounds it (half to even, saturated), kept as float32."""
    lo, hi = np.float32(0), np.float32(255)
    for i in range(acc.size):
        out[i] = min(max(np.rint(acc[i]), lo), hi)


@njit(cache=True, nogil=True)
def normalise(pixels: np.ndarray, gains: np.ndarray, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """The network's (H, W, 3) float32 input of (H, W, 3) float32 pixel values: each channel times its gain
    (``colour.blue_gains``; all 1: the pixels as they are, the same bits as without), clipped to 0–255, then
    ``(pixel − mean) / std``. Why one compiled pass: as broadcast torch ops over the channels-last input
    the blue lift cost several times what it costs on contiguous memory."""
    h, w, _ = pixels.shape
    flat = pixels.reshape(h * w * 3)
    out = np.empty(h * w * 3, np.float32)
    g0, g1, g2 = np.float32(gains[0]), np.float32(gains[1]), np.float32(gains[2])
    m0, m1, m2, s0, s1, s2 = mean[0], mean[1], mean[2], std[0], std[1], std[2]
    lo, hi = np.float32(0), np.float32(255)
    for i in range(0, flat.size, 3):
        out[i] = (min(max(flat[i] * g0, lo), hi) - m0) / s0
        out[i + 1] = (min(max(flat[i + 1] * g1, lo), hi) - m1) / s1
        out[i + 2] = (min(max(flat[i + 2] * g2, lo), hi) - m2) / s2
    return out.reshape(h, w, 3)


@njit(cache=True, nogil=True)
def grid_colour(pixels: np.ndarray, step: int) -> np.ndarray:
    """On the grid of every ``step``-th pixel each way of an (H, W, 3) float32 image of pixel values: its mean
    colour (R, G, B) and ``colour.relative_chroma`` — each grid pixel's colour about that mean, its grey taken
    out, the absolute values' mean over the grid's mean grey level (at least 1) — as four float64 values. The
    colour checks of every frame in one pass instead of several small torch ops on the grid."""
    h, w, _ = pixels.shape
    r = g = b = 0.0
    n = 0
    for i in range(0, h, step):
        for j in range(0, w, step):
            r += pixels[i, j, 0]
            g += pixels[i, j, 1]
            b += pixels[i, j, 2]
            n += 1
    r, g, b = r / n, g / n, b / n
    spread = 0.0
    for i in range(0, h, step):
        for j in range(0, w, step):
            dr, dg, db = pixels[i, j, 0] - r, pixels[i, j, 1] - g, pixels[i, j, 2] - b
            grey = (dr + dg + db) / 3.0
            spread += abs(dr - grey) + abs(dg - grey) + abs(db - grey)
    out = np.empty(4)
    out[0], out[1], out[2] = r, g, b
    out[3] = spread / (3 * n) / max((r + g + b) / 3.0, 1.0)
    return out


def warm_up() -> None:
    """Compile (or load from the cache) every kernel for the array types the detector hands them, so
    that no frame waits for it — some run only on rare frames (the parallel-row search when the
    ground seed finds nothing)."""
    f64, i32 = np.zeros(4), np.zeros((4, 5), np.int32)
    line_scan_sums(np.zeros((4, 4), np.float32), 1.0, 0.0, 0, 3)
    band_range_sums(i32, np.zeros((2, 4)), f64)
    sharpest_profile(f64, f64, f64, f64, 1.0, 0.5, 4)
    ground_points(np.zeros((4, 4), np.bool_), f64, f64, 1.0, 1.0)
    refine_fit(i32, i32, 1.0, 1.0, 2, 1, 8)
    band_cover(i32, 1.0, f64, f64 + 1.0, f64, f64, 4)
    cumulative_row_sums(np.zeros((4, 4), np.bool_))
    fit_moments(f64, f64, f64)
    rotated_curve_y(0.0, 0.0, 0.0, 0.1, f64, np.arange(4.0))
    band_centroids(i32, i32, f64, f64)
    band_points(i32, i32, f64, f64 + 1.0, f64, np.ones(4, np.bool_), 1.0, 0.1, 1.0, 0.5, 1.0, 0.0)
    curve_residuals(f64, f64, 0.0, 0.0, 0.0)
    pixels = area_resize(np.zeros((6, 5, 3), np.uint8), 4, 4)
    normalise(pixels, np.ones(3, np.float32), np.zeros(3, np.float32), np.ones(3, np.float32))
    grid_colour(pixels, 4)
