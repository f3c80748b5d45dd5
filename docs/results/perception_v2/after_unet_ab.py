"""Everything after the U-Net, an older checkout against this one: the same answers, and the time.

    git worktree add /tmp/croprow_base 79d15c8
    python docs/results/perception_v2/after_unet_ab.py --data ../shared/data/crdld_v1 --base /tmp/croprow_base

The U-Net's masks of the ``crdld_v1/test`` frames are made once (this checkout's network); then both
versions of ``CropRowDetector.locate`` (Triangle Scan + refinement, ground curve, row end, spacing)
run on every mask in four settings (defaults, no nearest-row seed, 3 anchor candidates, the paper's
anchor strip; each frame's inliers fed back as remembered points), alternating which goes first, one
torch thread. Prints the largest relative difference of any output and the median per-frame times.
"""
from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from ab import base_package  # this folder's shared A/B helpers


def _summary(d) -> list:
    ln, g = d.line, d.ground
    out = [() if ln is None else (ln.lx1, ln.lx2, ln.confidence, float(ln.anchor_fallback), ln.anchor_y)]
    out.append(() if g is None else (g.y0, g.psi, g.kappa, g.offset, g.heading, g.curvature, g.confidence, g.near,
                                     g.far, float(g.inliers.sum())))
    out.append(tuple(v for uv in d.curve_px for v in uv))
    out.append(() if d.row_end is None else (d.row_end.distance, d.row_end.confidence, d.row_end.lateral))
    out.append(() if d.row_spacing is None else (d.row_spacing,))
    return out


def _worst(a: list, b: list) -> float:
    """Largest relative difference between two summaries; inf when their shapes differ."""
    worst = 0.0
    for x, y in zip(a, b):
        if len(x) != len(y):
            return math.inf
        for u, v in zip(x, y):
            if not (math.isnan(u) and math.isnan(v)):
                worst = max(worst, abs(u - v) / max(1.0, abs(u)))
    return worst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="crdld_v1 folder")
    ap.add_argument("--base", type=Path, required=True, help="checkout of the older version")
    args = ap.parse_args()
    torch.set_num_threads(1)
    base_det, base_curve, base_tsm = base_package(args.base, "detector", "curve", "tsm")
    from croprow_perception import curve, detector, tsm

    new = detector.CropRowDetector(None)
    old = base_det.CropRowDetector(None)
    frames = sorted((args.data / "test" / "image").glob("*.jpg"))
    masks = []
    for f in frames:
        rgb = cv2.cvtColor(cv2.imread(str(f)), cv2.COLOR_BGR2RGB)
        masks.append((new.segment(rgb), (rgb.shape[1], rgb.shape[0])))
    settings = [({}, {}), ({"curve": {"nearest_row": False}}, {}), ({"tsm": {"anchor_candidates": 3}}, {}),
                ({"tsm": {"near_strip_start": 0.0}}, {})]
    worst, t_old, t_new, n = 0.0, [], [], 0
    for over, _ in settings:
        for d, mod_curve, mod_tsm in ((new, curve, tsm), (old, base_curve, base_tsm)):
            d.curve = mod_curve.CurveParams(**over.get("curve", {}))
            d.tsm = mod_tsm.TSMParams(**over.get("tsm", {}))
        mem_old = mem_new = None
        for i, (prob, size) in enumerate(masks):
            runs = [(old, t_old, "o"), (new, t_new, "n")][:: 1 if i % 2 == 0 else -1]
            got = {}
            for d, times, key in runs:
                t0 = time.perf_counter()
                got[key] = d.locate(prob, size, remembered=mem_old if key == "o" else mem_new)
                times.append((time.perf_counter() - t0) * 1000)
            worst = max(worst, _worst(_summary(got["o"]), _summary(got["n"])))
            n += 1
            mem_old = None if got["o"].ground is None else got["o"].ground.inliers[::2] - np.array([0.05, 0.0])
            mem_new = None if got["n"].ground is None else got["n"].ground.inliers[::2] - np.array([0.05, 0.0])
    t_old, t_new = np.array(t_old), np.array(t_new)
    print(f"{n} frames x settings compared; largest relative difference of any output: {worst:.3g}")
    print(f"after the U-Net, median ms: base {np.median(t_old):.2f}, this checkout {np.median(t_new):.2f}; "
          f"per-frame ratio (median) {np.median(t_new / t_old):.3f}")


if __name__ == "__main__":
    main()
