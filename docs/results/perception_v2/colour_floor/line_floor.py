"""Session 23's look at what is left of ΔLx2: the Triangle Scan + refinement on the labels' own masks at
the default network's input (the line fitting's floor), the refinement changed where ΔLx2 is read (the
image's bottom rows left out, the near rows weighted more, more rounds), and how much of the mean the
worst frames carry — on the CRDLD test split and on the train split's upright frames (central row within
20° of vertical), scored as ``croprow eval`` scores them.

    python docs/results/perception_v2/colour_floor/line_floor.py --data ../shared/data/crdld_v1

Measured (``line_floor.txt``): the labels' masks 0.178° / 1.27 px (test, median 0.14 px) and 0.407° / 2.67
(train): the fit is not what is left. No variant of the refinement moves both sets: bottom 6 rows left
out 0.978° / 7.26 px (test), 1.357° / 10.27 (train); near rows ×3 0.988° / 7.20, 1.386° / 10.32; 5 rounds
0.985° / 7.24, 1.362° / 10.26 (the default 0.983° / 7.23, 1.357° / 10.26). The 10 worst test frames
carry 17 % of the summed ΔLx2 (without them 6.28 px), the 25 worst 32 % (5.46 px).
"""
from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from croprow_perception.dataset import list_pairs, read_label, read_rgb
from croprow_perception.detector import CropRowDetector
from croprow_perception.groundtruth import central_row_from_label
from croprow_perception.metrics import line_error
from croprow_perception.tsm import RowLine, TSMParams, row_sums, triangle_scan


def frames(det: CropRowDetector, folder: Path, upright_only: bool):
    """(network probability, label mask at the network's input, the labelled central line) per frame."""
    w, h = det.size
    for img_p, lab_p in tqdm(list_pairs(folder), desc=folder.name, unit="img"):
        rgb = read_rgb(img_p)
        truth = central_row_from_label(read_label(lab_p))
        if truth is None:
            continue
        truth = truth.scaled(rgb.shape[1], rgb.shape[0])
        if upright_only and abs(truth.theta_deg) > 20:
            continue
        yield det.segment(rgb), read_label(lab_p, (w, h)).astype(np.float32), truth


def refine(mask: np.ndarray, top: float, bottom: float, rounds: int = 3, skip_bottom: int = 0,
           near_weight: float = 0.0) -> tuple[float, float] | None:
    """``kernels.refine_fit`` in numpy (the same rounds; one vote per image row), with the changes tried."""
    h, w = mask.shape
    r = max(2, int(round(TSMParams().refine_band * w)))
    cols = np.arange(w)
    for it in range(rounds):
        ys, cx = [], []
        for y in range(h - skip_bottom):
            c = int(np.clip(np.rint(top + (bottom - top) * y / (h - 1)), -r - 1, w + r + 1))
            a, e = max(c - r, 0), min(c + r + 1, w)
            mass = mask[y, a:e].sum()
            if mass > 0.5:
                cx.append((mask[y, a:e] * cols[a:e]).sum() / mass)
                ys.append(y)
        if len(ys) < max(8, h // 10):
            return None
        ys, cx = np.array(ys, float), np.array(cx)
        wt = 1 + near_weight * ys / (h - 1)
        if it > 0:
            wt[np.abs(cx - (top + (bottom - top) * ys / (h - 1))) >= max(1.5, 0.5 * r)] = 0
        if wt.sum() <= 0:
            return None
        a, b = np.polyfit(ys, cx, 1, w=np.sqrt(wt))
        top, bottom = b, a * (h - 1) + b
    return top, bottom


def variant(**kw):
    unrefined = replace(TSMParams(), refine=False)

    def line(prob: np.ndarray) -> RowLine | None:
        ln = triangle_scan(prob, unrefined)
        if ln is None:
            return None
        fit = refine((prob > 0.5).astype(np.float64), ln.lx1, ln.lx2, **kw)
        if fit is None:
            return ln
        return RowLine(fit[0], fit[1], ln.width, ln.height, ln.confidence, ln.anchor_fallback, True)
    return line


def shipped(prob: np.ndarray) -> RowLine | None:
    return triangle_scan(prob, TSMParams(), row_sums(prob > 0.5))


def score(maps: list[np.ndarray], truths: list[RowLine], fn) -> tuple[np.ndarray, np.ndarray, int]:
    th, lx, missed = [], [], 0
    for m, t in zip(maps, truths):
        ln = fn(m)
        if ln is None:
            missed += 1
            continue
        e = line_error("", ln.scaled(t.width, t.height), t, ("all",))
        th.append(e.dtheta_deg)
        lx.append(e.dlx2_px)
    return np.array(th), np.array(lx), missed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="CRDLD folder with train/ and test/")
    ap.add_argument("--model", default=None)
    args = ap.parse_args()
    det = CropRowDetector(args.model, threads=2)
    tried = {"the shipped refinement": shipped, "its numpy copy": variant(),
             "bottom 3 rows left out": variant(skip_bottom=3), "bottom 6 rows left out": variant(skip_bottom=6),
             "bottom 11 rows left out": variant(skip_bottom=11), "5 rounds": variant(rounds=5),
             "near rows x2": variant(near_weight=1.0), "near rows x3": variant(near_weight=2.0)}
    for split in ("test", "train"):
        probs, labels, truths = zip(*frames(det, args.data / split, split == "train"))
        print(f"{split} ({len(truths)} frames{', upright' if split == 'train' else ''})")
        th, lx, _ = score(list(labels), truths, shipped)
        print(f"  the labels' own masks: {th.mean():.3f}° / {lx.mean():.2f} px (median {np.median(lx):.2f} px)")
        for name, fn in tried.items():
            th, lx, missed = score(list(probs), truths, fn)
            print(f"  {name}: {th.mean():.3f}° / {lx.mean():.2f} px, {missed} without a line")
        th, lx, _ = score(list(probs), truths, shipped)
        worst = np.sort(lx)[::-1]
        for k in (5, 10, 25, 50):
            print(f"  the {k} worst frames: {worst[:k].sum() / worst.sum():.0%} of the summed ΔLx2, "
                  f"the others {worst[k:].mean():.2f} px")


if __name__ == "__main__":
    main()
