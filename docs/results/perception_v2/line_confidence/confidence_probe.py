"""Which per-frame number ranks the line's error best? Candidates computed from each frame's row
probabilities and the reported line, against the Triangle Scan's own score.

``score`` is the ``line.confidence`` the detector reports; at 2cb8181 that was the scan's score, so
``confidence_probe.txt`` is reproduced there:

    git worktree add ../croprow-2cb8181 2cb8181 && cd ../croprow-2cb8181 && python <this file> \
        --data ../shared/data/crdld_v1/test --data runs/upright --data runs/simheld7

(``runs/…`` are this checkout's, so from the worktree give them as ``../main/runs/…`` or wherever the checkout
lies; ``runs/upright``: links to the 509 upright frames of CRDLD train, ``runs/simheld7``: ``croprow sim
dataset --n 400 --vary --seed 7 --set field.row_extension=0``.) On the current tree ``score`` prints the
detector's confidence, which is ``below_on``: the mean probability along the line from the anchor's row
down (``tsm.line_support``), better than the scan's score on all three sets. On the upright train frames
``mean_on`` (all rows) ranks a little better still (−0.290 against −0.268), but it counts the rows above
the anchor, where a row that ends inside the image (the last metres of a row, a headland) has no plants:
``below_on`` counts the rows the score counts, so a row end lowers it no more than it lowers the score.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from croprow_perception.detector import CropRowDetector, DetectorConfig
from croprow_perception.evaluation.evaluate import labelled_frames
from croprow_perception.evaluation.metrics import line_error


def features(prob: np.ndarray, line) -> dict:
    h, w = prob.shape
    ln = line.scaled(w, h)
    ys = np.arange(h)
    xs = ln.lx1 + (ln.lx2 - ln.lx1) * ys / (h - 1)
    on = prob[ys, np.clip(np.round(xs).astype(int), 0, w - 1)]
    near, below = ys >= h // 2, ys >= int(ln.anchor_y)
    return {"score": line.confidence, "mean_on": on.mean(), "near_on": on[near].mean(),
            "below_on": on[below].mean(), "near_cover": (on[near] > 0.5).mean()}


def rho(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.corrcoef(np.argsort(np.argsort(a)), np.argsort(np.argsort(b)))[0, 1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, action="append", required=True)
    ap.add_argument("--block", type=int, default=17, help="bootstrap runs of consecutive frames")
    args = ap.parse_args()
    det = CropRowDetector(DetectorConfig(model_path=None, threads=2))
    rng = np.random.default_rng(0)
    for folder in args.data:
        rows = []
        for img_p, rgb, truth in labelled_frames(folder, progress=True):
            d = det.detect(rgb)
            if d.line is not None:
                rows.append(features(d.prob, d.line) | {"dth": line_error(img_p.stem, d.line, truth).dtheta_deg})
        dth = np.array([r["dth"] for r in rows])
        print(f"{folder}: {len(rows)} frames with a line, mean |Δθ| {dth.mean():.3f}°")
        for k in rows[0]:
            if k == "dth":
                continue
            v = np.array([r[k] for r in rows])
            low = np.argsort(v)[: len(v) // 10]
            print(f"  {k:10s} ρ with |Δθ| {rho(v, dth):+.3f}, least confident tenth {dth[low].mean():.2f}°, "
                  f"percentiles 1/10/50 " + " ".join(f"{p:.2f}" for p in np.percentile(v, [1, 10, 50])))
        s, m, n = (np.array([r["score"] for r in rows]), np.array([r["below_on"] for r in rows]), len(rows))
        diffs = []
        for _ in range(2000):
            idx = np.concatenate([np.arange(a, a + args.block)
                                  for a in rng.integers(0, n - args.block + 1, -(-n // args.block))])[:n]
            diffs.append(rho(m[idx], dth[idx]) - rho(s[idx], dth[idx]))
        print(f"  ρ(below_on) − ρ(score) {rho(m, dth) - rho(s, dth):+.3f}, 95 % "
              f"{np.percentile(diffs, 2.5):+.3f} … {np.percentile(diffs, 97.5):+.3f} (runs of {args.block})")


if __name__ == "__main__":
    with torch.inference_mode():
        main()
