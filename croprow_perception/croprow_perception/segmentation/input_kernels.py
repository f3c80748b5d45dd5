"""Compiled loops that make the network's input of a frame: the area resize, the colour checks' grid
statistics and the normalisation with the colour lift (``detector.prepare``, ``colour``; numba, no ROS).

Why: as array code these are several passes of small operations over the frame, each paying its call
cost. Each loop here is compiled on first use and cached next to this file (``cache=True``; where that
folder is read-only numba uses the user's cache); ``detector.warm_up_kernels`` compiles or loads them at
the detector's start-up, so that no frame waits for it.
The area resize is OpenCV's own algorithm, bit for bit. ``tests/test_fast_paths.py`` holds each loop to
the OpenCV or torch code it replaced.
"""
from __future__ import annotations

import numpy as np
from numba import njit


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
    """Compile (or load from the cache) each loop for the array types the detector hands it."""
    pixels = area_resize(np.zeros((6, 5, 3), np.uint8), 4, 4)
    normalise(pixels, np.ones(3, np.float32), np.zeros(3, np.float32), np.ones(3, np.float32))
    grid_colour(pixels, 4)
