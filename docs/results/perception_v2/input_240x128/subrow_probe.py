"""A sub-row row end, tried and not kept (session 16): after ``find_row_end`` the end is moved from the
centre of the last occupied image row toward the next (farther) row, to where the probability in the
row's band crosses its threshold — ``max``: the band's largest probability against 0.5; ``sum``: its
summed probability against the occupancy threshold (max(1, 0.25 × the band's half-width)). Prints the
mean / standard deviation of the error (m) per distance, for ``now`` (as shipped) and both variants, on
``row_end_probe.py``'s frames.

    python docs/results/perception_v2/input_240x128/subrow_probe.py MODEL [MODEL ...]
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from croprow_perception.detector import CropRowDetector
from croprow_perception.row_end import RowEndParams

sys.path.insert(0, str(Path(__file__).resolve().parent))
from row_end_probe import AHEAD, frames  # noqa: E402


def _band_value(prob: np.ndarray, row: int, centre: float, half: float, how: str) -> float:
    lo, hi = int(max(0, np.floor(centre - half))), int(min(prob.shape[1], np.floor(centre + half) + 1))
    seg = prob[row, lo:hi]
    return float(seg.max() if how == "max" else seg.sum())


def estimate(det: CropRowDetector, d, how: str) -> float:
    """The row end (m) of detection ``d`` as shipped (``now``) or moved by ``how`` (``max`` / ``sum``)."""
    if d.row_end is None:
        return np.nan
    prob = d.prob
    cam = det.camera_for(d.width, d.height).scaled(prob.shape[1], prob.shape[0])
    p = RowEndParams()
    fwd, ratio = cam.mount.forward, 1.0 - p.canopy_height / cam.mount.height
    raw = fwd + (d.row_end.distance - fwd) / ratio  # the mask's end, before the canopy correction
    gx, s = cam.row_ground(np.arange(prob.shape[0], dtype=float))
    i = int(np.nanargmin(np.abs(gx - raw)))
    v = float(i)
    if how != "now":
        rows = np.array([i, i - 1])
        centre = cam.cx - d.ground.y_at(gx[rows]) / s[rows]
        half = p.band / s[rows]
        a, b = (_band_value(prob, r, c, h, how) for r, c, h in zip(rows, centre, half))
        level = 0.5 if how == "max" else max(1.0, 0.25 * half[0])
        v = i - (float(np.clip((a - level) / (a - b), 0, 1)) if a > b else 0.0)
    g, _ = cam.row_ground(np.array([v]))
    return fwd + (g[0] - fwd) * ratio


def main(models: list[str]) -> None:
    shots = list(frames())
    for path in models:
        det = CropRowDetector(path, threads=2)
        res = {k: {a: [] for a in AHEAD} for k in ("now", "max", "sum")}
        for _, ahead, rgb in shots:
            d = det.detect(rgb)
            for k in res:
                res[k][ahead].append(estimate(det, d, k) - ahead)
        print(path)
        for k, per in res.items():
            cells = [f"{a}: {np.nanmean(e):+.3f}/{np.nanstd(e):.3f}" for a, e in per.items() if np.isfinite(e).any()]
            print(f"  {k}: " + "  ".join(cells))


if __name__ == "__main__":
    main(sys.argv[1:])
