"""The paper's crop-row metrics (sec. 4.4): Δθ, ΔLx2 at a reference width, ε and detection rate."""
from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from ..rowline.tsm import RowLine

REFERENCE_WIDTH = 512  # ΔLx2 is reported in pixels of a 512 px wide image, as in the paper
# a frame "off" the row: a line this far from the truth steers the robot onto a neighbouring row or the
# crop (at 512 px, 25 px at the bottom edge is about a third of a 0.5 m row spacing); a missed line counts too
TAIL_THETA_DEG = 5.0
TAIL_LX2_PX = 25.0


@dataclass(frozen=True)
class LineError:
    name: str
    dtheta_deg: float | None  # None when the detector found nothing
    dlx2_px: float | None
    categories: tuple[str, ...] = ()
    confidence: float | None = None  # the detector's own confidence in the line (None: not given)

    @property
    def detected(self) -> bool:
        return self.dtheta_deg is not None


def line_error(name: str, pred: RowLine | None, truth: RowLine, categories: tuple[str, ...] = ()) -> LineError:
    """|Δθ| in degrees and |ΔLx2| in reference-width pixels; both lines must share an image size."""
    if pred is None:
        return LineError(name, None, None, categories)
    conf = float(pred.confidence) if math.isfinite(pred.confidence) else None
    pred = pred.scaled(truth.width, truth.height) if (pred.width, pred.height) != (truth.width, truth.height) else pred
    dtheta = abs(pred.theta_deg - truth.theta_deg)
    dlx2 = abs(pred.lx2 - truth.lx2) * REFERENCE_WIDTH / truth.width
    return LineError(name, dtheta, dlx2, categories, conf)


def _ranks(values: np.ndarray) -> np.ndarray:
    """Ranks 0..n-1, ties sharing their mean rank (as Spearman's ρ needs)."""
    order = np.argsort(values, kind="stable")
    ranks = np.empty(len(values))
    ranks[order] = np.arange(len(values))
    for v in np.unique(values):
        tie = values == v
        if tie.sum() > 1:
            ranks[tie] = ranks[tie].mean()
    return ranks


def confidence_report(errors: list[LineError], share: float = 0.1) -> dict:
    """Does the confidence predict the error? Spearman's ρ between confidence and |Δθ| (and |ΔLx2|) over
    the detected images (negative = lower confidence, larger error) and the mean errors of the
    ``share`` least confident images against the rest."""
    found = [e for e in errors if e.detected and e.confidence is not None]
    if len(found) < 10:
        return {}
    conf = np.array([e.confidence for e in found])
    th = np.array([e.dtheta_deg for e in found])
    lx = np.array([e.dlx2_px for e in found])

    if np.ptp(conf) == 0:  # one confidence for all (predictions without one): nothing to rank
        return {}

    def rho(a: np.ndarray, b: np.ndarray) -> float:
        ra, rb = _ranks(a), _ranks(b)
        return float(np.corrcoef(ra, rb)[0, 1]) if rb.std() > 0 else 0.0

    k = max(1, int(round(share * len(found))))
    low = np.argsort(conf, kind="stable")[:k]
    rest = np.setdiff1d(np.arange(len(found)), low)
    return {"spearman_confidence_dtheta": rho(conf, th), "spearman_confidence_dlx2": rho(conf, lx),
            "least_confident_share": share, "least_confident_images": k,
            "least_confident_dtheta_mean_deg": float(th[low].mean()),
            "least_confident_dlx2_mean_px": float(lx[low].mean()),
            "others_dtheta_mean_deg": float(th[rest].mean()) if len(rest) else None,
            "others_dlx2_mean_px": float(lx[rest].mean()) if len(rest) else None}


def summarise(errors: list[LineError], theta_max: float | None = None, lx2_max: float | None = None,
              block: int = 1) -> dict:
    """Means, medians, p90s, detection rate and ε with explicit normalisers (default: the maxima); each
    mean's bootstrap interval resamples blocks of ``block`` consecutive images (``bootstrap_interval``)."""
    n = len(errors)
    found = [e for e in errors if e.detected]
    out: dict = {"images": n, "detected": len(found), "detection_rate": (len(found) / n) if n else math.nan}
    out.update(tail(errors))
    if not found:
        out.update(dict.fromkeys(
            ["dtheta_mean_deg", "dtheta_median_deg", "dtheta_p90_deg", "dtheta_p95_deg", "dlx2_mean_px",
             "dlx2_median_px", "dlx2_p90_px", "dlx2_p95_px", "epsilon", "theta_max_deg", "lx2_max_px"], None))
        out.update(dtheta_interval_deg=(None, None), dlx2_interval_px=(None, None))
        return out
    th, lx = _error_series(found)
    tmax = theta_max if theta_max is not None else float(th.max())
    lmax = lx2_max if lx2_max is not None else float(lx.max())
    # Eq. (6); an undetected image counts as the maximum error in both terms
    terms = [(e.dtheta_deg / tmax if tmax else 0) + (e.dlx2_px / lmax if lmax else 0) if e.detected else 2.0
             for e in errors]
    out.update(
        dtheta_mean_deg=float(th.mean()), dtheta_median_deg=float(np.median(th)),
        dtheta_p90_deg=float(np.percentile(th, 90)), dtheta_p95_deg=float(np.percentile(th, 95)),
        dlx2_mean_px=float(lx.mean()), dlx2_median_px=float(np.median(lx)), dlx2_p90_px=float(np.percentile(lx, 90)),
        dlx2_p95_px=float(np.percentile(lx, 95)),
        epsilon=float(1 - sum(terms) / (2 * n)), theta_max_deg=tmax, lx2_max_px=lmax,
        dtheta_interval_deg=bootstrap_interval(th, block=block), dlx2_interval_px=bootstrap_interval(lx, block=block),
    )
    return out


def off_row(e: LineError) -> bool:
    """Whether a frame's line is in the tail: missed, or more than TAIL_THETA_DEG / TAIL_LX2_PX off."""
    return not e.detected or e.dtheta_deg > TAIL_THETA_DEG or e.dlx2_px > TAIL_LX2_PX


def tail(errors: list[LineError]) -> dict:
    """The tail as its own figures: the share of frames off the row (``off_row``) and of those missed."""
    n = len(errors)
    off = sum(off_row(e) for e in errors)
    missed = sum(not e.detected for e in errors)
    return {"off_row": off, "off_row_share": off / n if n else math.nan,
            "missed_share": missed / n if n else math.nan}


def _error_series(found: list[LineError]) -> tuple[np.ndarray, np.ndarray]:
    """|Δθ| and |ΔLx2| of detected images, in the set's order."""
    return np.array([e.dtheta_deg for e in found]), np.array([e.dlx2_px for e in found])


BOOTSTRAP_DRAWS = 2000


def bootstrap_interval(values, level: float = 0.95, draws: int = BOOTSTRAP_DRAWS, seed: int = 0,
                       block: int = 1) -> tuple:
    """The percentile bootstrap interval of the mean of ``values`` (``draws`` resamples from a fixed seed,
    so a report repeats exactly). Why: on the 250 CRDLD test frames the default's mean Δθ has an interval
    of ≈ ±0.2° (in blocks; docs/results/perception_v2/flip_below/eval.md), wider than the gaps between
    networks — a mean without its interval overstates what a test split can tell apart.
    ``block`` > 1: the circular block bootstrap (Politis & Romano 1992) — runs of ``block`` consecutive
    values, wrapping at the end — for values in the order they were recorded (the frames of a drive or a
    bag), which are not independent; ``block`` 1 draws single values, the plain bootstrap."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return (None, None)
    # at most a third of the values a block, as block_length caps it: a category of 40 images in blocks
    # of the whole set's 16 would be resampled from two or three runs
    n, b = v.size, max(1, min(int(block), v.size // 3))
    starts = np.random.default_rng(seed).integers(0, n, size=(draws, -(-n // b)))
    idx = ((starts[:, :, None] + np.arange(b)) % n).reshape(draws, -1)[:, :n]
    means = v[idx].mean(axis=1)
    tail = (1 - level) / 2 * 100
    return float(np.percentile(means, tail)), float(np.percentile(means, 100 - tail))


def autocorrelation(values, lags: int) -> np.ndarray:
    """The sample autocorrelations of ``values`` at lags 1 … ``lags`` (the biased estimator, over n)."""
    x = np.asarray(values, dtype=float)
    x = x - x.mean()
    var = float(x @ x)
    if var == 0:
        return np.zeros(lags)
    return np.array([float(x[k:] @ x[:x.size - k]) / var if k < x.size else 0.0 for k in range(1, lags + 1)])


def block_length(values) -> int:
    """The circular block bootstrap's block length for ``values`` in their recorded order, chosen from
    their autocorrelation (Politis & White 2004, corrected by Patton, Politis & White 2009: a flat-top
    lag window as wide as twice the last significant lag, the block that minimises the variance
    estimate's mean squared error). Mostly 1–3 for values without serial correlation (250 normal values,
    seeds 0–29: 1–7, median 1); the 224×160 network's |Δθ| on the CRDLD test frames, numbered along their drives
    (autocorrelation 0.15, 0.35, 0.18, 0.22 at lags 1–4), gets 12 (its interval 0.93–1.19° with single
    frames, 0.86–1.29° with such blocks)."""
    x = np.asarray(values, dtype=float)
    n = x.size
    if n < 8 or np.ptp(x) == 0:
        return 1
    k_n = max(5, int(np.ceil(np.sqrt(np.log10(n)))))
    m_max = int(np.ceil(np.sqrt(n))) + k_n
    rho = autocorrelation(x, m_max + k_n)
    significant = np.abs(rho) >= 2 * np.sqrt(np.log10(n) / n)
    # the first lag m after which k_n autocorrelations in a row are insignificant
    m_hat = next((m for m in range(m_max + 1) if not significant[m:m + k_n].any()), m_max)
    window = min(2 * max(m_hat, 1), m_max)
    k = np.arange(1, window + 1)
    lam = np.where(k / window <= 0.5, 1.0, 2 * (1 - k / window))
    acv = rho[:window]  # in units of the variance: the ratio below does not depend on it
    g = float(np.sum(2 * lam * k * acv))
    long_run = 1 + float(np.sum(2 * lam * acv))
    if long_run <= 0:
        return 1
    b = (2 * g * g / (4 / 3 * long_run ** 2)) ** (1 / 3) * n ** (1 / 3)
    return int(max(1, min(round(b), np.ceil(min(3 * np.sqrt(n), n / 3)))))


def paired_difference(errors: list[LineError], baseline: dict[str, tuple[float, float]],
                      level: float = 0.95, block: int = 1) -> dict:
    """``errors`` against a baseline's (|Δθ|, |ΔLx2|) of the same images (by name): the mean difference
    (negative: ``errors`` smaller) with its paired bootstrap interval (blocks of ``block`` images), over
    the images both detected, and on how many of them each was the better in Δθ. The pairing removes
    what the images share — the hard frames are hard for both — so it separates two models the unpaired
    intervals cannot."""
    pairs = [(e.dtheta_deg, e.dlx2_px, *baseline[e.name]) for e in errors
             if e.detected and baseline.get(e.name) is not None]
    if not pairs:
        return {"images": 0}
    a = np.array(pairs, dtype=float)
    dth, dlx = a[:, 0] - a[:, 2], a[:, 1] - a[:, 3]
    return {"images": len(pairs), "dtheta_diff_deg": float(dth.mean()),
            "dtheta_diff_interval_deg": bootstrap_interval(dth, level, block=block),
            "dlx2_diff_px": float(dlx.mean()), "dlx2_diff_interval_px": bootstrap_interval(dlx, level, block=block),
            "dtheta_better": int((dth < 0).sum()), "dtheta_worse": int((dth > 0).sum()), "level": level,
            "block": block}


def report_block(errors: list[LineError]) -> int:
    """One block length for a whole report: the larger of what |Δθ| and |ΔLx2| (the detected images,
    in the set's order) each call for (``block_length``)."""
    found = [e for e in errors if e.detected]
    return max(block_length(s) for s in _error_series(found)) if found else 1


def by_category(errors: list[LineError], block: int = 1) -> dict[str, dict]:
    """summarise() per category (an image may carry several), with the whole set's normalisers."""
    overall = summarise(errors)
    groups: dict[str, list[LineError]] = defaultdict(list)
    for e in errors:
        for cat in e.categories:
            groups[cat].append(e)
    return {
        cat: summarise(errs, overall.get("theta_max_deg"), overall.get("lx2_max_px"), block)
        for cat, errs in sorted(groups.items())
    }


def fmt(v: float | None, nd: int = 2) -> str:
    """A number for a report's table; "–" for none."""
    return "–" if v is None else f"{v:.{nd}f}"


def span(interval, nd: int = 2) -> str:
    """An interval (lo, hi) for a report's table as "lo–hi"; "–" for none."""
    lo, hi = interval if interval else (None, None)
    return "–" if lo is None else f"{lo:.{nd}f}–{hi:.{nd}f}"


def markdown_table(rows: dict[str, dict]) -> str:
    """A markdown table of summaries keyed by row name."""
    head = (f"| set | images | detected | Δθ mean (°) | 95 % interval | Δθ median | ΔLx2 mean (px@{REFERENCE_WIDTH}) "
            f"| 95 % interval | ΔLx2 median | ε | Δθ p95 | ΔLx2 p95 | off row (> {TAIL_THETA_DEG:g}° / "
            f"{TAIL_LX2_PX:g} px or missed) |\n")
    head += "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    f = fmt  # short, for the long row below
    for name, s in rows.items():
        head += (f"| {name} | {s['images']} | {100 * s['detection_rate']:.1f} % | {f(s['dtheta_mean_deg'])} | "
                 f"{span(s.get('dtheta_interval_deg'))} | {f(s['dtheta_median_deg'])} | {f(s['dlx2_mean_px'])} | "
                 f"{span(s.get('dlx2_interval_px'), 1)} | {f(s['dlx2_median_px'])} | {f(s['epsilon'], 3)} | "
                 f"{f(s.get('dtheta_p95_deg'))} | {f(s.get('dlx2_p95_px'), 1)} | "
                 f"{s.get('off_row', 0)} ({100 * s.get('off_row_share', 0.0):.1f} %) |\n")
    return head
