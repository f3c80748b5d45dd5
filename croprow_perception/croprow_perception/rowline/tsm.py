"""Triangle Scan Method (de Silva et al. 2023, sec. 4.2) plus a sub-pixel line refinement.

Numpy, with the inner loops compiled (``tsm_kernels``). Every hyperparameter is resolution independent:
positions are fractions of the image width, heights fractions of the image height. Paper values
(512 px): B = 190, C = 350, preset anchor 277, s = 0.2, anchor threshold 0.4·h.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from croprow_msgs_py.config import setting

from .tsm_kernels import cumulative_row_sums, line_scan_sums, refine_fit


@dataclass(frozen=True)
class TSMParams:
    """Hyperparameters of the Triangle Scan Method (fractions of the image size)."""

    # 0.25 rather than the paper's 0.2: on the validation frames and the simulator's held-out renders a taller
    # strip misplaces fewer anchors (docs/results/tail/decisions.md)
    strip_scale: float = setting(0.25, 's: anchor strip height h = s·H')
    anchor_threshold: float = setting(0.4, 'peak column sum must reach this fraction of h')
    begin: float = setting(190 / 512, 'B: left end of the bottom scan segment')
    cease: float = setting(350 / 512, 'C: right end of the bottom scan segment')
    preset_anchor: float = setting(277 / 512, "anchor used when the strip has no strong column")
    anchor_min: float = setting(0.0, "Amin: anchor search range (authors' code)")
    anchor_max: float = setting(1.0, 'Amax: right end of the anchor search range')
    anchor_candidates: int = setting(
        1, "beyond the paper: line-scan from this many column-sum peaks, keep the best line (1 = paper)")
    anchor_strip_start: float = setting(
        0.0, "beyond the paper: top of the anchor strip as a fraction of H (0 = the top edge, paper); "
             "a lower strip sees nearer rows, which curvature has bent less")
    near_strip_start: float = setting(
        0.25, "beyond the paper: also anchor in a strip starting here (fraction of H, 0 = off) and keep "
              "that line when it scores near_strip_margin better (curved rows bend away far ahead)")
    near_strip_margin: float = setting(0.1, "score advantage the near-strip line needs over the paper's line")
    anchor_shift_steps: int = setting(0, "authors' code: move the strip down by h this often before the preset")
    mask_threshold: float = setting(0.5, 'probability above which a pixel belongs to a row')
    min_confidence: float = setting(0.05, "below this line-scan score nothing is reported (the line's reported "
                                          "confidence is another number: line_support)")
    wide_scan_below: float = setting(
        0.1, "beyond the paper: B..C winner weaker than this → scan the whole bottom edge (0 = off, "
             "paper); 0.1 = lines as weak as those the controller's min_confidence 0.1 discards (CRDLD test "
             "unchanged)")
    wide_min_confidence: float = setting(
        0.0, "a line the wide scan found is kept only when its confidence reaches this; else the B..C line "
             "stands (or none): an unsure line to the image edge is not the central row")
    # an anchor-fallback line (the preset anchor, no strong column) this unsure is no row: on the
    # simulator's held-out renders nearly every such line is off the row (docs/results/tail/decisions.md)
    fallback_min_confidence: float = setting(
        0.3, "a line from the preset anchor (anchor_fallback) is reported only when its confidence reaches this; "
             "else no row")
    refine: bool = setting(True, 'fit the line to the mask pixels around the TSM answer')
    refine_band: float = setting(0.025, 'half-width of the refinement band (fraction of width)')
    refine_iterations: int = setting(3, "fit / reject-outliers rounds of the refinement")

    def __post_init__(self) -> None:
        checks = {
            "strip_scale": 0 < self.strip_scale <= 1,
            "anchor_threshold": 0 <= self.anchor_threshold <= 1,
            "begin": 0 <= self.begin < self.cease,
            "cease": self.begin < self.cease <= 1,
            "preset_anchor": 0 <= self.preset_anchor <= 1,
            "anchor_min": 0 <= self.anchor_min < self.anchor_max,
            "anchor_max": self.anchor_min < self.anchor_max <= 1,
            "anchor_shift_steps": self.anchor_shift_steps >= 0,
            "anchor_candidates": self.anchor_candidates >= 1,
            "mask_threshold": 0 <= self.mask_threshold < 1,
            "min_confidence": 0 <= self.min_confidence <= 1,
            "wide_scan_below": 0 <= self.wide_scan_below <= 1,
            "wide_min_confidence": 0 <= self.wide_min_confidence <= 1,
            "fallback_min_confidence": 0 <= self.fallback_min_confidence <= 1,
            "anchor_strip_start": 0 <= self.anchor_strip_start and self.anchor_strip_start + self.strip_scale <= 1,
            "near_strip_start": 0 <= self.near_strip_start and self.near_strip_start + self.strip_scale <= 1,
            "near_strip_margin": 0 <= self.near_strip_margin <= 1,
            "refine_band": 0 < self.refine_band < 0.5,
            "refine_iterations": self.refine_iterations >= 1,
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"invalid TSM parameter(s): {', '.join(f'{k}={getattr(self, k)!r}' for k in bad)}")



@dataclass(frozen=True)
class RowLine:
    """The central crop row in image pixels: x at the top edge (y = 0) and bottom edge (y = H-1)."""

    lx1: float
    lx2: float
    width: int
    height: int
    confidence: float  # 0..1, ``line_support``: the mean row probability along the line
    anchor_fallback: bool
    refined: bool = False
    anchor_y: float = 0.0  # row of the anchor point actually used
    wide: bool = False  # its bottom point was found by the wide scan of the whole bottom edge

    @property
    def theta_rad(self) -> float:
        """Heading of the row relative to the image vertical, atan((Lx2 − Lx1)/H)."""
        return math.atan((self.lx2 - self.lx1) / self.height)

    @property
    def theta_deg(self) -> float:
        return math.degrees(self.theta_rad)

    def x_at(self, y: float) -> float:
        return self.lx1 + (self.lx2 - self.lx1) * y / (self.height - 1)

    def scaled(self, width: int, height: int) -> "RowLine":
        """The same line in an image of another size (e.g. network input → camera frame)."""
        sx = width / self.width
        return RowLine(
            self.lx1 * sx, self.lx2 * sx, width, height, self.confidence, self.anchor_fallback,
            self.refined, self.anchor_y * height / self.height, self.wide,
        )


def _plateau_centre(values: np.ndarray) -> tuple[int, float]:
    """Index of the maximum; for a flat top, the middle of the run that holds the first maximum."""
    peak = float(values.max())
    first = int(values.argmax())
    run = first
    while run + 1 < values.size and values[run + 1] >= peak:
        run += 1
    return (first + run) // 2, peak


def _peaks(values: np.ndarray, count: int, separation: int) -> list[int]:
    """Indices of up to ``count`` highest values at least ``separation`` apart (plateaus → centre)."""
    order = np.argsort(-values, kind="stable")
    chosen: list[int] = []
    for i in order[: max(count * separation * 4, 64)]:
        if values[i] <= 0 or len(chosen) == count:
            break
        if all(abs(int(i) - c) >= separation for c in chosen):
            chosen.append(int(i))
    out = []
    for c in chosen:  # centre of the flat top around each peak
        lo = hi = c
        while lo > 0 and values[lo - 1] >= values[c]:
            lo -= 1
        while hi + 1 < values.size and values[hi + 1] >= values[c]:
            hi += 1
        out.append((lo + hi) // 2)
    return out


def anchor_scan(mask: np.ndarray, p: TSMParams) -> tuple[list[tuple[float, float, bool]], bool]:
    """Step 1: anchor candidates (x, y, is_preset) from column sums of the top strip, and whether
    no column reached the threshold (the paper's fallback condition).

    Paper mode (``anchor_candidates`` = 1): the strongest column if it reaches the threshold, else
    the preset anchor (optionally after shifting the strip down). With more candidates, the strongest
    column peaks of the first strip that has any row pixels compete with the preset anchor; the line
    scan decides.
    """
    h_img, w_img = mask.shape
    h = max(1, int(round(p.strip_scale * h_img)))
    a_lo = int(round(p.anchor_min * (w_img - 1)))
    a_hi = int(round(p.anchor_max * (w_img - 1))) + 1
    start = int(round(p.anchor_strip_start * h_img))
    preset = (p.preset_anchor * (w_img - 1), float(start), True)
    candidates: list[tuple[float, float, bool]] = []
    for step in range(p.anchor_shift_steps + 1):
        y0 = start + step * h
        if y0 + h > h_img:
            break
        sums = mask[y0 : y0 + h, a_lo:a_hi].sum(axis=0)
        if sums.max() > p.anchor_threshold * h:
            if p.anchor_candidates == 1:
                return [(float(a_lo + _peaks(sums, 1, 1)[0]), float(y0), False)], False
            peaks = _peaks(sums, p.anchor_candidates, max(2, int(0.04 * w_img)))
            return [(float(a_lo + i), float(y0), False) for i in peaks] + [preset], False
        if not candidates and p.anchor_candidates > 1 and sums.max() > 0:
            peaks = _peaks(sums, p.anchor_candidates, max(2, int(0.04 * w_img)))
            candidates = [(float(a_lo + i), float(y0), False) for i in peaks]
    return candidates + [preset], True


def line_scan(mask: np.ndarray, ax: float, ay: float, begin: float, cease: float) -> tuple[float, float]:
    """Step 2: bottom point Lx2 maximising the mask sum along anchor→P, P on begin..cease; returns (x, score)."""
    h_img, w_img = mask.shape
    b = int(round(begin * (w_img - 1)))
    c = int(round(cease * (w_img - 1)))
    # one sample per image row from the anchor down, for every candidate (compiled: the gather of
    # ≈ 100 × 190 samples cost 50–60 µs a scan in numpy, 2–4 scans a frame)
    sums = line_scan_sums(mask, ax, ay, b, c)
    idx, peak = _plateau_centre(sums)
    return float(b + idx), peak / (h_img - int(ay))


def refine_line(mask: np.ndarray, lx_top: float, lx_bottom: float, p: TSMParams,
                sums: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[float, float] | None:
    """Least-squares fit x = a·y + b to per-row mask centroids inside a band around a line, each image row
    with mask in the band one vote; ``sums``: ``row_sums(mask)`` when already made."""
    h_img, w_img = mask.shape
    r = max(2, int(round(p.refine_band * w_img)))
    csum, csum_u = sums or row_sums(mask)
    # compiled: each round was ≈ 20 array operations on 190 rows (0.24 ms a frame in numpy)
    found, top, bottom = refine_fit(csum, csum_u, float(lx_top), float(lx_bottom), r, p.refine_iterations,
                                    max(8, h_img // 10))
    return (top, bottom) if found else None


def line_support(prob: np.ndarray, lx_top: float, lx_bottom: float, ay: float) -> float:
    """The line's confidence: the mean row probability along the line from (``lx_top``, 0) to
    (``lx_bottom``, H − 1), one sample (the nearest column) in each image row from the anchor's row ``ay``
    down — the rows the scan's score counts; a sample outside the image counts 0. Why not the score
    itself: the score is the thresholded mask's share along the scanned line, before the refinement
    moves it; the network's own probability along the line it reports ranks the error better (Spearman ρ
    with |Δθ| on upright training frames −0.208 → −0.268, rendered frames −0.417 → −0.480: the probe in
    ``docs/results/perception_v2/line_confidence/``). From the anchor down, as the score: a row ending
    inside the image has no plants above it."""
    h_img, w_img = prob.shape
    ys = np.arange(int(ay), h_img)
    if ys.size == 0:
        return 0.0
    xs = np.rint(lx_top + (lx_bottom - lx_top) * ys / max(1, h_img - 1)).astype(np.intp)
    inside = (xs >= 0) & (xs < w_img)
    return min(1.0, max(0.0, float(prob[ys[inside], xs[inside]].sum(dtype=np.float64)) / ys.size))


def row_sums(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-row cumulative sums of a 0/1 mask and of its column index ((H, W+1) int32, exact): the row
    pixels in columns [lo, hi) of row y number ``s[y, hi] − s[y, lo]``. Made once per frame for the
    refinement, the ground curve, the row end and the spacing."""
    return cumulative_row_sums(mask if mask.dtype == np.bool_ else mask > 0)


def _best_line(mask: np.ndarray, anchors: list[tuple[float, float, bool]], params: TSMParams):
    """Line scans from each anchor; (ax, lx2, score, ay, is_preset, wide) of the best, None without anchors."""
    best = None
    for ax, ay, is_preset in anchors:
        lx2, score = line_scan(mask, ax, ay, params.begin, params.cease)
        wide = False
        if score < params.wide_scan_below:  # the row may meet the bottom edge outside B..C
            wide_x, wide_score = line_scan(mask, ax, ay, 0.0, 1.0)
            if wide_score > score:
                lx2, score, wide = wide_x, wide_score, True
        if best is None or score > best[2]:
            best = (ax, lx2, score, ay, is_preset, wide)
    return best


@lru_cache(maxsize=16)
def _near_strip(params: TSMParams) -> TSMParams:
    """The parameters of the near-strip anchor scan (a dataclass ``replace`` validates every field:
    ≈ 30 µs a frame, once per parameter set here)."""
    return replace(params, anchor_strip_start=params.near_strip_start, anchor_shift_steps=0)


def triangle_scan(prob: np.ndarray, params: TSMParams = TSMParams(),
                  sums: tuple[np.ndarray, np.ndarray] | None = None) -> RowLine | None:
    """Run TSM on a row-probability (or binary) mask of shape (H, W); None when no row is found.
    ``sums``: ``row_sums`` of the thresholded mask, when the caller has made them."""
    if prob.ndim != 2 or prob.shape[0] < 8 or prob.shape[1] < 8:
        raise ValueError(f"mask must be a 2-D array of at least 8x8, got shape {prob.shape}")
    mask = (prob > params.mask_threshold).astype(np.float32)
    if not mask.any():
        return None
    line = _scan(prob, mask, params, sums)
    if line is not None and line.wide and line.confidence < params.wide_min_confidence:
        line = _scan(prob, mask, _without_wide_scan(params), sums)
    if line is not None and line.anchor_fallback and line.confidence < params.fallback_min_confidence:
        return None
    return line


@lru_cache(maxsize=16)
def _without_wide_scan(params: TSMParams) -> TSMParams:
    return replace(params, wide_scan_below=0.0)


def _scan(prob: np.ndarray, mask: np.ndarray, params: TSMParams, sums) -> RowLine | None:
    """Anchor, line scan (the near strip's too), refinement and the line's support."""
    h_img, w_img = mask.shape
    best = _best_line(mask, anchor_scan(mask, params)[0], params)
    if params.near_strip_start > 0:
        near = _best_line(mask, [a for a in anchor_scan(mask, _near_strip(params))[0] if not a[2]], params)
        if near is not None and near[2] > best[2] + params.near_strip_margin:
            best = near
    ax, lx2, score, ay, fallback, wide = best
    if score < params.min_confidence:
        return None
    # extrapolate the anchor → Lx2 segment to the top edge so that Lx1 is always at y = 0
    top = ax - (lx2 - ax) * ay / max(1.0, h_img - 1 - ay)
    refined = False
    if params.refine:
        fit = refine_line(mask, top, lx2, params, sums)
        if fit is not None:
            top, lx2 = fit
            refined = True
    # a map of probabilities is read as it is; any other (a label, a 0/255 mask) as the mask
    support = prob if prob.dtype.kind == "f" else mask
    return RowLine(top, lx2, w_img, h_img, line_support(support, top, lx2, ay), fallback, refined, ay, wide)


@dataclass(frozen=True)
class WindowParams:
    """The online scan window (node parameters ``window.*``): the paper's future work."""

    enabled: bool = setting(False, "B..C and the anchor range follow where the row met the bottom edge and the "
                                   "anchor strip in the last frames, instead of fixed fractions")
    half_width: float = setting(0.12, "half-width of B..C around the last Lx2 (fraction of W)", 0.02, 0.5)
    anchor_half_width: float = setting(0.2, "half-width of the anchor range around the last anchor (fraction of W)",
                                       0.02, 0.5)
    reset_after: int = setting(3, "frames without a row before the window falls back to the fixed B..C", 1, 1000)

    def __post_init__(self) -> None:
        if not (0 < self.half_width <= 0.5 and 0 < self.anchor_half_width <= 0.5 and self.reset_after >= 1):
            raise ValueError("window: half widths within 0..0.5, reset_after >= 1")


class ScanWindow:
    """Per-video state: centres B..C on the last Lx2 and the anchor range on the last anchor, bounded to
    the image; forgets after ``reset_after`` frames without a row. Single images stay stateless."""

    def __init__(self, params: WindowParams = WindowParams()) -> None:
        self.p = params
        self.reset()

    def reset(self) -> None:
        self._bottom: float | None = None
        self._anchor: float | None = None
        self._missed = 0

    def params_for(self, base: TSMParams) -> TSMParams:
        """The Triangle Scan parameters for the next frame."""
        if not self.p.enabled or self._bottom is None:
            return base

        def span(centre: float, half: float) -> tuple[float, float]:
            lo = min(max(centre - half, 0.0), 1.0 - 2 * half)
            return lo, min(lo + 2 * half, 1.0)

        begin, cease = span(self._bottom, self.p.half_width)
        a_min, a_max = span(self._anchor, self.p.anchor_half_width)
        return replace(base, begin=begin, cease=cease, anchor_min=a_min, anchor_max=a_max)

    def update(self, line: RowLine | None) -> None:
        if line is None:
            self._missed += 1
            if self._missed >= self.p.reset_after:
                self.reset()
            return
        self._missed = 0
        self._bottom = line.lx2 / (line.width - 1)
        self._anchor = min(max(line.x_at(line.anchor_y) / (line.width - 1), 0.0), 1.0)
