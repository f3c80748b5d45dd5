"""The central row as a curve on the ground: y(x) = y0 + ψ·x + κ·x²/2 in base_link (pure numpy).

Starting from the Triangle Scan's line, each image row of the mask gives the centroid of the row
pixels inside a band around the current curve; image rows are lines of constant ground x, so each
centroid is one ground point (x, y). A weighted least-squares fit with outlier rejection, repeated a
few times, follows the row as it bends away where the straight line cannot, and the band (in metres
on the ground, not pixels) keeps the neighbouring rows out. The errors at the robot (lateral offset,
heading, curvature) are read off the curve at its point nearest the robot centre.

Signs (REP-103, as ``croprow_msgs_py/line.py``): offset > 0 when the row is left of the robot,
heading > 0 when the row turns left of the robot's heading, curvature > 0 when it bends left.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import ClassVar

import numpy as np

from croprow_msgs_py.config import setting

from ..rowline.tsm import row_sums
from .curve_kernels import (
    band_centroids,
    band_cover,
    band_points,
    band_range_sums,
    curve_residuals,
    fit_moments,
    ground_points,
    rotated_curve_y,
    sharpest_profile,
)
from .ground import GroundCamera

NEAR_START = 2.5  # m: the first fit uses the rows up to here
MIN_SPAN = 1.0  # m of ground the fitted rows must span: a blob is no row
# the seed's histogram across the rows: 3 cm bins over ±2 m (made once: np.linspace costs ≈ 20 µs)
_SEED_STEP, _SEED_HALF_RANGE = 0.03, 2.0
_SEED_BINS = np.linspace(-_SEED_HALF_RANGE, _SEED_HALF_RANGE, int(round(2 * _SEED_HALF_RANGE / _SEED_STEP)) + 1)
_SEED_CENTRES = 0.5 * (_SEED_BINS[:-1] + _SEED_BINS[1:])


@dataclass(frozen=True)
class CurveParams:
    """How the row curve is fitted (node parameters ``curve.*``, flags ``--curve-*``)."""

    # earlier names of fields: a value given by one is refused, naming the field's name now
    RENAMED: ClassVar[dict[str, str]] = {"band": "band_m", "max_range": "max_range_m", "memory": "memory_m"}
    enabled: bool = setting(True, "fit the central row as a curve on the ground (errors in m and rad)")
    band_m: float = setting(0.15, "half-width (m on the ground) of the band around the row that is fitted", 0.02, 1.0)
    max_range_m: float = setting(7.0, "farthest ground distance (m) used; far rows are few pixels wide", 2.0, 30.0)
    min_mass: float = setting(0.5, "row pixels an image row needs inside the band to count", 0.0, 100.0)
    iterations: int = setting(4, "fit / re-centre / reject-outliers rounds", 1, 20)
    curvature_prior: float = setting(
        0.01, "ridge weight on κ (m²) ≈ (position noise / expected κ)²: pulls a short fit towards a straight row",
        0.0, 1000.0)
    max_curvature: float = setting(0.25, "|κ| bound (1/m; 0.25 = a 4 m radius)", 0.0, 10.0)
    memory_m: float = setting(2.5, "metres of travel the row's points are remembered in the odometry frame and "
                                 "fitted with the current frame (bridges gaps; 0 = off; needs odometry)", 0.0, 20.0)
    memory_weight: float = setting(1.0, "weight of all remembered points together against the current frame's",
                                   0.0, 10.0)
    nearest_row: bool = setting(True, "follow the parallel row nearest the robot centre, not the one the "
                                      "Triangle Scan chose (at large headings a neighbour)")

    def __post_init__(self) -> None:
        if not (0 < self.band_m and 0 < self.max_range_m and self.iterations >= 1 and self.curvature_prior >= 0
                and self.max_curvature >= 0 and self.min_mass >= 0):
            raise ValueError("curve: band_m, max_range_m > 0, iterations >= 1, curvature_prior, max_curvature, "
                             "min_mass >= 0")


@dataclass(frozen=True)
class GroundRow:
    """The fitted row in base_link and the robot's errors against it."""

    y0: float  # m, the curve's y at x = 0
    psi: float  # slope dy/dx at x = 0
    kappa: float  # 1/m, second derivative of y(x)
    offset: float  # m, signed distance from the robot centre to the row (+ = row left)
    heading: float  # rad, the row's tangent at that point relative to the robot's x axis (+ = left)
    curvature: float  # 1/m, signed curvature there (+ = bends left)
    confidence: float  # 0..1: share of the image rows in range that saw the row, times the fit quality
    near: float  # m, nearest and farthest ground x that the fit used
    far: float
    inliers: np.ndarray | None = field(default=None, repr=False, compare=False)  # (N, 2) current-frame x, y


    def y_at(self, x):
        x = np.asarray(x, dtype=np.float64)
        return self.y0 + self.psi * x + 0.5 * self.kappa * x * x


def fit_quadratic(x: np.ndarray, y: np.ndarray, w: np.ndarray, prior: float, kmax: float) -> tuple[float, float, float]:
    """Weighted least squares y = a + b·x + c·x²/2 with a ridge on c; c clipped to ±kmax.

    All the weighted moments come from one compiled pass over (1, x, x²/2, y) and the 3 × 3 normal
    equations are solved in Python (117 µs a fit with np.stack + np.linalg.solve, 31 with a 4 × 4
    matrix product, now ≈ 10 here)."""
    g = fit_moments(x, y, w).tolist()
    lhs = [g[0][:3], g[1][:3], g[2][:3]]
    lhs[2][2] += prior * g[0][0]
    sol = solve_small(lhs, [g[0][3], g[1][3], g[2][3]])
    if sol is None:
        return math.nan, math.nan, math.nan
    a, b, c = sol
    if abs(c) > kmax:  # refit the line with the curvature held at its bound
        c = math.copysign(kmax, c)
        sol = solve_small([lhs[0][:2], lhs[1][:2]], [g[0][3] - c * g[0][2], g[1][3] - c * g[1][2]])
        if sol is None:
            return math.nan, math.nan, math.nan
        a, b = sol
    return float(a), float(b), float(c)


def solve_small(m: list[list[float]], v: list[float]) -> list[float] | None:
    """x with m·x = v for a 2 × 2 or 3 × 3 system, by cofactors (2.6 µs here; np.linalg.solve 15–20
    µs); None when it is singular."""
    if len(v) == 2:
        (a, b), (c, d) = m
        det = a * d - b * c
        if det == 0.0 or not math.isfinite(det):
            return None
        return [(d * v[0] - b * v[1]) / det, (a * v[1] - c * v[0]) / det]
    (a11, a12, a13), (a21, a22, a23), (a31, a32, a33) = m
    c11, c12, c13 = a22 * a33 - a23 * a32, a23 * a31 - a21 * a33, a21 * a32 - a22 * a31
    c21, c22, c23 = a13 * a32 - a12 * a33, a11 * a33 - a13 * a31, a12 * a31 - a11 * a32
    c31, c32, c33 = a12 * a23 - a13 * a22, a13 * a21 - a11 * a23, a11 * a22 - a12 * a21
    det = a11 * c11 + a12 * c12 + a13 * c13
    if det == 0.0 or not math.isfinite(det):
        return None
    b1, b2, b3 = v
    return [(c11 * b1 + c21 * b2 + c31 * b3) / det, (c12 * b1 + c22 * b2 + c32 * b3) / det,
            (c13 * b1 + c23 * b2 + c33 * b3) / det]


def median_1d(a: np.ndarray) -> float:
    """np.median of a 1-D array without its wrappers (≈ 60 → 12 µs at 150 values here)."""
    n = a.size
    part = np.partition(a, [(n - 1) // 2, n // 2])
    return float(part[n // 2]) if n % 2 else float(0.5 * (part[n // 2 - 1] + part[n // 2]))


def linspace(start: float, stop: float, num: int) -> np.ndarray:
    """np.linspace(start, stop, num) for scalars, to the last bit, without its wrapper (≈ 20 µs here,
    paid several times a frame)."""
    if num == 1:
        return np.array([float(start)])
    y = _arange(num) * ((stop - start) / (num - 1)) + start
    y[-1] = stop
    return y


@lru_cache(maxsize=8)
def _arange(num: int) -> np.ndarray:
    out = np.arange(num, dtype=np.float64)
    out.flags.writeable = False
    return out


def rotate(x: np.ndarray, y: np.ndarray, angle: float) -> tuple[np.ndarray, np.ndarray]:
    c, s = math.cos(angle), math.sin(angle)
    return x * c + y * s, -x * s + y * c


def _curve_y(fit, rot: float, gx: np.ndarray) -> np.ndarray:
    """y at base_link x = ``gx`` of the curve y'(x') = a + b·x' + c·x'²/2 fitted in a frame turned by ``rot``."""
    a, b, c = fit
    if rot == 0.0:
        return a + b * gx + 0.5 * c * gx * gx
    xs = linspace(-1.0, float(gx.max()) / max(math.cos(rot), 0.3) + 2.0, 400)
    return rotated_curve_y(a, b, c, rot, gx, xs)  # compiled: 8 array operations and a sort in numpy


def nearest_parallel_row(csum: np.ndarray, gx: np.ndarray, s: np.ndarray, cx: float, fit, band: float,
                         near: np.ndarray) -> float:
    """Lateral shift (m) of the fitted row to the parallel row nearest the robot centre.

    Rows are parallel on the ground; the Triangle Scan picks the row that meets the image bottom
    nearest its centre, which at large headings is a neighbour. Shifted copies of the near fit are
    scored by the row pixels they cover; among the rows (score peaks of at least half the best), the
    one whose offset at the robot is smallest wins.
    """
    a, b, c = fit
    shifts = np.arange(-1.2, 1.2 + 1e-9, band / 3)
    y = a + b * gx[near] + 0.5 * c * gx[near] ** 2
    centres = cx - (y[None, :] + shifts[:, None]) / s[near][None, :]
    score = band_range_sums(csum[near], centres, band / s[near]).sum(axis=1)  # compiled band sums
    if score.max() <= 0:
        return 0.0
    peaks = [i for i in range(len(shifts)) if score[i] >= 0.5 * score.max()
             and score[i] >= score[max(i - 1, 0)] and score[i] >= score[min(i + 1, len(shifts) - 1)]]
    return float(min((shifts[i] for i in peaks), key=lambda d: abs(errors_at_robot(a + d, b, c)[0])))


def image_rows(mask: np.ndarray, camera: GroundCamera, max_range: float,
               sums: tuple[np.ndarray, np.ndarray] | None = None) -> _ImageRows:
    """The mask's image rows up to ``max_range`` m as ground geometry (``camera``: of the image the mask
    was made from); built once per frame and handed to the fit, the row end and the spacing.
    ``sums``: ``tsm.row_sums(mask)``, when already made (the refinement uses them too)."""
    h, w = mask.shape
    return _ImageRows(mask, camera.scaled(w, h), max_range, sums)


def row_spacing(mask: np.ndarray, camera: GroundCamera, row: "GroundRow", reach: float = 3.5,
                band: float = 0.05, rows: _ImageRows | None = None) -> float | None:
    """Distance (m, across the rows) from the fitted row to its neighbours, measured in the mask.

    Copies of the row shifted sideways by 0.3–1.2 m are scored by how much of their band (up to
    ``reach`` m ahead, inside the picture) row pixels cover; on each side the nearest peak that
    scores at least 30 % of the row's own is a neighbour. None when neither side shows one.
    """
    h, w = mask.shape
    img = (rows or image_rows(mask, camera, reach)).within(reach)
    if img.rows.size < 8:
        return None
    y = row.y_at(img.gx)
    half = band / img.s

    shifts = np.arange(0.30, 1.2 + 1e-9, 0.01)
    # the row itself and both sides in one pass (compiled: 183 shifts × ≈ 150 image rows were ten
    # (183, 150) arrays in numpy, 0.3 ms a frame)
    shares = band_cover(img.csum, img.cx, y, img.s, np.concatenate([np.zeros(1), shifts, -shifts]), half, w)
    own = float(shares[0])
    found = []
    for part in (shares[1:shifts.size + 1], shares[shifts.size + 1:]):
        score = np.convolve(part, np.ones(5) / 5, mode="same")
        # the nearest local peak: the next-but-one row (2 × spacing) may score higher
        k = np.arange(3, len(shifts) - 3)
        peaks = k[(score[k] >= 0.3 * own) & (score[k] >= score[k - 1]) & (score[k] > score[k + 1])]
        if own > 0 and peaks.size:
            found.append(float(shifts[peaks[0]]))
    if not found:
        return None
    return sum(found) / len(found) * math.cos(row.heading)  # shifts are along y; rows are spaced across


_FINE_STEPS = np.radians(np.arange(-3.0, 3.0 + 1e-9, 1.0))


@lru_cache(maxsize=4)
def _coarse_directions(max_angle_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The seed's first directions, 6° apart over ±``max_angle_deg``: angles, their tangents, cosines."""
    angles = np.radians(np.arange(-max_angle_deg, max_angle_deg + 1e-9, 6.0))
    return angles, np.array([math.tan(a) for a in angles]), np.array([math.cos(a) for a in angles])


def seed_on_ground(mask_rows: np.ndarray, gx: np.ndarray, s: np.ndarray, cx: float, reach: float,
                   max_angle_deg: float = 40.0) -> tuple[float, float] | None:
    """(y0, slope) of the straight row nearest the robot, from the mask alone: the near mask pixels
    on the ground, the direction along which they line up best (sharpest histogram across it), and
    of that histogram's peaks the one nearest the robot centre. Independent of the Triangle Scan,
    whose line at large headings may lie on a neighbour row or between rows."""
    x, y = ground_points(mask_rows, gx, s, cx, reach)
    if len(x) < 20:
        return None

    def sharpest(angles: np.ndarray, tan: np.ndarray, cos: np.ndarray) -> tuple[float, np.ndarray]:
        """The angle across which the points line up best, and their histogram across it (compiled:
        in numpy, (angles × points) arrays and a bincount were 0.45 of the curve's 1.1 ms a frame)."""
        k, profile = sharpest_profile(x, y, tan, cos, _SEED_HALF_RANGE, _SEED_STEP, _SEED_CENTRES.size)
        return float(angles[k]), profile

    # coarse 6° then 1° steps: the band fit that follows refines the direction anyway
    best, _ = sharpest(*_coarse_directions(max_angle_deg))
    fine = best + _FINE_STEPS
    angle, profile = sharpest(fine, np.array([math.tan(a) for a in fine]), np.array([math.cos(a) for a in fine]))
    h = np.convolve(profile, [0.25, 0.5, 0.25], mode="same")
    c = h[1:-1]
    peaks = np.nonzero((c >= h[:-2]) & (c > h[2:]) & (c >= 0.3 * h.max()))[0] + 1
    if not peaks.size:
        return None
    d = float(_SEED_CENTRES[peaks[int(np.argmin(np.abs(_SEED_CENTRES[peaks])))]])  # the first of the nearest
    return d / math.cos(angle), math.tan(angle)


def errors_at_robot(y0: float, psi: float, kappa: float) -> tuple[float, float, float]:
    """(offset, heading, curvature) at the curve's point nearest the robot centre (Newton steps)."""
    x = 0.0
    for _ in range(5):  # minimise x² + y(x)²
        y = y0 + psi * x + 0.5 * kappa * x * x
        dy = psi + kappa * x
        g = x + y * dy
        h = 1 + dy * dy + y * kappa
        if h <= 1e-9:
            break
        x -= g / h
    y = y0 + psi * x + 0.5 * kappa * x * x
    dy = psi + kappa * x
    sign = 1.0 if y - dy * x >= 0 else -1.0  # which side of the tangent the robot centre lies on
    return sign * math.hypot(x, y), math.atan(dy), kappa / (1 + dy * dy) ** 1.5


def row_picker(idx: np.ndarray) -> slice | np.ndarray:
    """An index for the sorted rows ``idx``: a slice when they are consecutive (as the rows in range
    are: ground x falls with the image row), so that the arrays cut with it are views, not copies."""
    if idx.size and int(idx[-1]) - int(idx[0]) + 1 == idx.size:
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


class _ImageRows:
    """The mask's image rows within range, as ground geometry, with cumulative sums so that the row
    pixels inside any band (and their centroid) cost O(1) per image row."""

    def __init__(self, mask: np.ndarray, cam: GroundCamera, max_range: float,
                 sums: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        gx, s = cam.row_ground(np.arange(mask.shape[0], dtype=np.float64))
        self.rows = np.nonzero(np.isfinite(gx) & (gx <= max_range) & (gx > 0))[0]
        pick = row_picker(self.rows)
        self.gx, self.s, self.cx = gx[pick], s[pick], cam.cx
        self.mask = mask[pick]
        # integer sums: exact, and ≈3x cheaper than float64 on these CPUs (0.9 → 0.3 ms at 256²)
        self.csum, self.csum_u = row_sums(self.mask) if sums is None else (a[pick] for a in sums)

    def within(self, max_range: float) -> "_ImageRows":
        """The same rows up to ``max_range`` (m): one set built per frame serves every reach."""
        keep = np.nonzero(self.gx <= max_range)[0]
        if keep.size == self.gx.size:
            return self
        pick = row_picker(keep)
        sub = object.__new__(_ImageRows)
        sub.rows, sub.gx, sub.s, sub.cx = self.rows[pick], self.gx[pick], self.s[pick], self.cx
        sub.mask, sub.csum, sub.csum_u = self.mask[pick], self.csum[pick], self.csum_u[pick]
        return sub

    def centre_of(self, y: np.ndarray) -> np.ndarray:
        """Image column of ground y at each image row."""
        return self.cx - y / self.s

    def band(self, centre_u: np.ndarray, band: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per image row: row pixels inside the band, their centroid column, the half-width in pixels."""
        half = band / self.s
        mass, cu = band_centroids(self.csum, self.csum_u, centre_u, half)
        return mass, cu, half


def fit_ground_row(prob: np.ndarray, lx_top: float, lx_bottom: float, camera: GroundCamera,
                   params: CurveParams = CurveParams(), mask_threshold: float = 0.5,
                   remembered: np.ndarray | None = None, rows: _ImageRows | None = None) -> GroundRow | None:
    """Fit the row around the straight line (lx_top at y = 0, lx_bottom at y = H−1, mask pixels) on
    the ground; ``camera`` is the camera of the image the mask was made from; ``remembered``: (N, 2)
    row points of earlier frames in this frame's base_link (``RowMemory``), fitted too. None when
    too little of the row is seen. ``rows``: ``image_rows`` of this mask, when already built."""
    h, w = prob.shape
    cam = camera.scaled(w, h)
    img = (rows or _ImageRows(prob > mask_threshold, cam, params.max_range_m)).within(params.max_range_m)
    if img.rows.size < 8:
        return None
    gx = img.gx
    seeded = seed_on_ground(img.mask, gx, img.s, cam.cx, NEAR_START) if params.nearest_row else None
    if seeded is not None:  # start on the row nearest the robot
        centre_u = img.centre_of(seeded[0] + seeded[1] * gx)
    else:  # start on the straight TSM line
        centre_u = lx_top + (lx_bottom - lx_top) * img.rows / (h - 1)
    mem = np.zeros((0, 2)) if remembered is None or params.memory_weight <= 0 else np.asarray(remembered)
    mem_keep = np.ones(len(mem), bool)
    keep = np.ones(gx.size, bool)
    fit, rot = None, 0.0  # the last fit and the angle of the frame it was made in
    # grow outward: the near rows first (where the straight line is right even on a bend), then
    # farther, each time re-centring the band on the curve's prediction
    reach = linspace(min(NEAR_START, params.max_range_m), params.max_range_m, params.iterations)
    for it in range(params.iterations):
        # fit in a frame turned by the heading so far: a row seen at an angle is no quadratic in
        # base_link (a 20 m radius at 8° is 1 cm off at the robot over 7 m of view)
        rot = math.atan(fit[1]) + rot if fit is not None and it > 0 else 0.0
        # the band's rows that count, their ground points, turned, and weights (metres per pixel grow
        # with distance: far rows weigh less; rows where rows merge are capped) in one compiled pass
        # (floats, whatever type a parameter was given as: another type would compile on a frame)
        counted, x_now, y_now, x_pts, y_pts, weight = band_points(
            img.csum, img.csum_u, centre_u, img.s, gx, keep, float(cam.cx), float(params.band_m), float(reach[it]),
            float(params.min_mass), math.cos(rot), math.sin(rot))
        if counted.size < 6:
            return None
        n_now = len(x_pts)
        if len(mem) and it > 0:  # remembered points join once the band is on the row
            x_pts, y_pts, weight = _with_memory(x_pts, y_pts, weight, mem[mem_keep], rot, params.memory_weight)
        prior = params.curvature_prior if it else 1e6  # the first, short reach fits a straight row
        fit = fit_quadratic(x_pts, y_pts, weight, prior, params.max_curvature)
        if not math.isfinite(fit[0]):
            return None
        resid = curve_residuals(x_pts, y_pts, *fit)
        y_curve = _curve_y(fit, rot, gx)
        if it == 0 and params.nearest_row and seeded is None:
            shift = nearest_parallel_row(img.csum, gx, img.s, cam.cx, fit, params.band_m, gx <= reach[0])
            if shift:
                fit = (fit[0] + shift, fit[1], fit[2])
                keep[:] = True
                centre_u = img.centre_of(y_curve + shift)
                continue
        if it == 0 and len(mem):
            # remembered points belong to the row they were fitted with, which after a turn (or a jump
            # to a neighbour) is not this one: keep those near this frame's own first fit
            xm, ym = rotate(mem[:, 0], mem[:, 1], rot)
            mem_keep &= np.abs(ym - (fit[0] + fit[1] * xm + 0.5 * fit[2] * xm ** 2)) <= 2 * params.band_m
        if it < params.iterations - 1:
            limit = max(0.5 * params.band_m, 3 * median_1d(resid))
            keep[counted[resid[:n_now] > limit]] = False
            mem_keep[np.nonzero(mem_keep)[0][resid[n_now:] > limit]] = False
            centre_u = img.centre_of(y_curve)
    return _result(fit, rot, x_now, y_now, resid, weight, counted.size / max(1, int((gx <= reach[-1]).sum())),
                   params.band_m, mem[mem_keep])


def _with_memory(x: np.ndarray, y: np.ndarray, w: np.ndarray, mem: np.ndarray, rot: float, share: float):
    """The current points with the remembered ones (turned into the fit's frame), which weigh together
    ``share`` times as much as the current frame."""
    xm, ym = rotate(mem[:, 0], mem[:, 1], rot)
    each = share * float(w.sum()) / max(len(xm), 1)
    return np.concatenate([x, xm]), np.concatenate([y, ym]), np.concatenate([w, np.full(len(xm), each)])


def _result(fit, rot: float, x_now: np.ndarray, y_now: np.ndarray, resid: np.ndarray, weight: np.ndarray,
            coverage: float, band: float, mem: np.ndarray) -> GroundRow | None:
    """The GroundRow of the last fit: errors at the robot, confidence, range, current inliers."""
    if x_now.max() - x_now.min() < MIN_SPAN:
        return None
    rms = math.sqrt(float((resid ** 2 * weight).sum() / weight.sum()))  # np.average, without its wrapper
    near = float(x_now.min())
    if len(mem):  # the remembered points reach nearer than the camera sees
        near = min(near, float(mem[:, 0].min()))
    offset, heading, curvature = errors_at_robot(*fit)  # distance and curvature do not change with rot
    heading += rot
    # the curve in base_link as a quadratic about x = 0 (for y_at and overlays)
    y0 = offset / math.cos(heading) if abs(heading) < 1.4 else offset
    return GroundRow(y0, math.tan(heading), curvature * (1 + math.tan(heading) ** 2) ** 1.5, offset, heading,
                     curvature, float(coverage) * max(0.0, 1.0 - rms / band), near, float(x_now.max()),
                     np.stack([x_now, y_now], axis=1))


class RowMemory:
    """Row points of recent frames kept in the odometry frame, handed back in the current base_link.

    The stretch of row just ahead of the robot (0–1.2 m, outside the camera's view) and a gap in
    the row were both seen well from farther back; odometry moves those points along with the
    robot so that the fit can use them. Points older than ``CurveParams.memory_m`` metres of travel,
    or behind the robot, or seen while it was heading more than ``MAX_TURN`` away from its heading now
    (after a headland turn the last row's points lie beside the new one), are forgotten.
    """

    NEAR_ONLY = 3.5  # m: only points this close are remembered (far ones are seen again anyway)
    MAX_POINTS = 3000  # the oldest go first (a robot standing still travels no distance)
    MAX_TURN = math.radians(120.0)  # a headland turn is 180°; a 90° correction keeps what was seen

    def __init__(self, travel: float) -> None:
        self.travel = travel
        self.reset()

    def reset(self) -> None:
        self._pts = np.zeros((0, 4))  # x, y in odom, odometer and yaw when seen

    def points_in(self, pose: tuple[float, float, float, float]) -> np.ndarray:
        """(N, 2) remembered points in base_link of ``pose`` = (x, y, yaw, odometer)."""
        x, y, yaw, odo = pose
        turned = np.abs(np.angle(np.exp(1j * (self._pts[:, 3] - yaw))))
        self._pts = self._pts[(odo - self._pts[:, 2] <= self.travel) & (turned <= self.MAX_TURN)]
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = self._pts[:, 0] - x, self._pts[:, 1] - y
        bx, by = c * dx + s * dy, -s * dx + c * dy
        ahead = bx > -0.3
        self._pts = self._pts[ahead]
        return np.stack([bx[ahead], by[ahead]], axis=1)

    def add(self, pose: tuple[float, float, float, float], points: np.ndarray) -> None:
        """Remember current-frame row points (N, 2, base_link of ``pose``)."""
        if self.travel <= 0 or points is None or not len(points):
            return
        points = points[points[:, 0] <= self.NEAR_ONLY]
        x, y, yaw, odo = pose
        c, s = math.cos(yaw), math.sin(yaw)
        ox, oy = x + c * points[:, 0] - s * points[:, 1], y + s * points[:, 0] + c * points[:, 1]
        self._pts = np.concatenate([self._pts, np.stack([ox, oy, np.full(len(ox), odo), np.full(len(ox), yaw)],
                                                        axis=1)])
        self._pts = self._pts[-self.MAX_POINTS:]
