"""Session 15's probe: where the central row's mask breaks near the robot, do its neighbours place it?

    python docs/results/perception_v2/input_256x112/neighbour_probe.py --data ../shared/data/crdld_v1 [--model M]

Parallel rows on flat ground cross each image row at equal spacing, so where the central row has no
mask in the lower part of the frame, the mid-line of the two neighbouring rows (each fitted to its
mask-run centres there) gives its position near the robot. For each frame: the shipped line, the
share of the lower image rows with mask inside the refinement band around it (the gate), and the
line with its bottom end moved to the neighbours' mid-line when that share is under a gate.

Measured (session 15, the 224x160 default; Δθ / ΔLx2, worst auto category):

    gate      0 (shipped)       0.2              0.4              0.6
    test      1.054° / 7.54 px  1.103° / 7.94    1.060° / 7.70    1.179° / 8.87   (6 / 15 / 28 frames moved)
    train     1.494° / 12.12    1.537° / 12.44   1.536° / 12.44   1.548° / 12.63

Worse at every gate: the nearest run beside the line is often not the neighbouring row (frame 118: the
right neighbour is faint near the robot, the next row's runs take its place; mid-line 118 px against
the truth's 158, the shipped 133), and the share of covered rows does not single out the broken
frames (111, 122: 0.79 and 0.88 with bottom errors of 21 and 12 px).
"""
from __future__ import annotations

import argparse
import pickle
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from line_variants import frames  # noqa: E402

from croprow_perception.detector import CropRowDetector  # noqa: E402
from croprow_perception.metrics import by_category, line_error, summarise  # noqa: E402
from croprow_perception.tsm import RowLine, TSMParams, triangle_scan  # noqa: E402

P = TSMParams()


def runs(row: np.ndarray) -> np.ndarray:
    """Centres of the runs of True in a 1-D mask."""
    d = np.diff(np.concatenate([[0], row.astype(np.int8), [0]]))
    starts, ends = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]
    return (starts + ends - 1) / 2.0


def robust_fit(ys: np.ndarray, xs: np.ndarray, tol: float, rounds: int = 3):
    keep = np.ones(len(ys), bool)
    for _ in range(rounds):
        if keep.sum() < 6:
            return None
        a, b = np.polyfit(ys[keep], xs[keep], 1)
        keep = np.abs(a * ys + b - xs) < tol
    return (a, b) if keep.sum() >= 6 else None


def analyse(prob: np.ndarray, lower: float = 0.5):
    mask = prob > P.mask_threshold
    line = triangle_scan(prob, P)
    if line is None:
        return None
    h, w = mask.shape
    r = max(2, int(round(P.refine_band * w)))
    y0 = int(lower * h)
    covered, left, right = 0, [], []
    for y in range(y0, h):
        xc = line.x_at(y)
        lo, hi = int(max(0, np.floor(xc - r))), int(min(w, np.ceil(xc + r) + 1))
        covered += bool(mask[y, lo:hi].any())
        c = runs(mask[y])
        lc, rc = c[c < xc - r], c[c > xc + r]
        if lc.size:
            left.append((y, lc.max()))
        if rc.size:
            right.append((y, rc.min()))
    share = covered / (h - y0)
    mid = None
    if len(left) >= 6 and len(right) >= 6:
        fl = robust_fit(*map(np.array, zip(*left)), tol=0.03 * w)
        fr = robust_fit(*map(np.array, zip(*right)), tol=0.03 * w)
        if fl is not None and fr is not None:
            yb = h - 1
            mid = 0.5 * ((fl[0] * yb + fl[1]) + (fr[0] * yb + fr[1]))
    return line, share, mid


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--model", default=None)
    ap.add_argument("--cache", type=Path, default=Path("runs/probe15"))
    args = ap.parse_args()
    path = args.cache / f"{Path(args.model or 'default').stem}.pkl"
    if path.is_file():
        recs = pickle.loads(path.read_bytes())
    else:
        det = CropRowDetector(args.model, threads=2)
        recs = {s: frames(det, args.data / s, upright_only=s == "train") for s in ("test", "train")}
        args.cache.mkdir(parents=True, exist_ok=True)
        path.write_bytes(pickle.dumps(recs))
    for split, rs in recs.items():
        found = [analyse(r["prob"]) for r in rs]
        for gate in (0.0, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7):
            errs, moved = [], 0
            for r, f in zip(rs, found):
                line = None
                if f is not None:
                    line, share, mid = f
                    if share < gate and mid is not None:
                        line = RowLine(line.lx1, mid, line.width, line.height, line.confidence,
                                       line.anchor_fallback, line.refined, line.anchor_y)
                        moved += 1
                errs.append(line_error(r["name"], None if line is None else line.scaled(r["w"], r["h"]),
                                       r["truth"], r["cats"]))
            s, cats = summarise(errs), by_category(errs)
            worst = max((v["dtheta_mean_deg"], k) for k, v in cats.items() if v["dtheta_mean_deg"] is not None)
            print(f"{split:5s} gate {gate:.1f}: moved {moved:3d}  {s['dtheta_mean_deg']:.3f}° "
                  f"{s['dlx2_mean_px']:.2f} px, worst {worst[1]} {worst[0]:.2f}°", flush=True)


if __name__ == "__main__":
    main()
