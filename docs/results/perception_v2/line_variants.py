"""Session 7's experiment: the central line found from cached U-Net masks in several ways.

    python docs/results/perception_v2/line_variants.py --data ../shared/data/crdld_v1 [--model M]

Segments the test split and the train frames whose labelled central row is within 20° of vertical
(the rest of train are ±45° rotated crops) once, then scores each variant with the paper's metrics.
Prints one line per split and variant; the table in README.md is its output.
"""
from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from croprow_perception.categories import auto_categories
from croprow_perception.dataset import list_pairs, read_label, read_rgb
from croprow_perception.detector import CropRowDetector
from croprow_perception.groundtruth import central_row_from_label
from croprow_perception.metrics import by_category, line_error, summarise
from croprow_perception.tsm import RowLine, TSMParams, triangle_scan

TSM_VARIANTS = {"default": {}, "refine band 2.5 %": dict(refine_band=0.025), "refine band 2 %": dict(refine_band=0.02),
                "refine band 3 %": dict(refine_band=0.03), "refine band 5 %": dict(refine_band=0.05),
                "5 refinement rounds": dict(refine_iterations=5), "mask threshold 0.4": dict(mask_threshold=0.4),
                "mask threshold 0.6": dict(mask_threshold=0.6), "3 anchor candidates": dict(anchor_candidates=3)}


def vanishing_point(prob: np.ndarray, rounds: int = 4) -> np.ndarray | None:
    """The point the rows' edges point at: least squares over mask-gradient lines, Cauchy-reweighted."""
    p = cv2.GaussianBlur(prob, (5, 5), 1.0)
    gx, gy = cv2.Sobel(p, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(p, cv2.CV_32F, 0, 1, ksize=3)
    mag = np.hypot(gx, gy)
    ys, xs = np.nonzero(mag > 0.1)
    if xs.size < 50:
        return None
    m = mag[ys, xs].astype(np.float64)
    nx, ny, w = gx[ys, xs] / m, gy[ys, xs] / m, m
    c = nx * xs + ny * ys
    vp = None
    for _ in range(rounds):
        a = np.array([[np.sum(w * nx * nx), np.sum(w * nx * ny)], [np.sum(w * nx * ny), np.sum(w * ny * ny)]])
        vp = np.linalg.solve(a, [np.sum(w * nx * c), np.sum(w * ny * c)])
        ang = (nx * vp[0] + ny * vp[1] - c) / (np.hypot(xs - vp[0], ys - vp[1]) + 1.0)
        w = m / (1 + (ang / 0.05) ** 2)
    return vp


def through_vanishing_point(prob: np.ndarray, line: RowLine, vp, p: TSMParams) -> RowLine:
    """The central row's centroids (refinement band around ``line``) fitted by a line through ``vp``."""
    h, w = prob.shape
    r = max(2, int(round(p.refine_band * w)))
    ys = np.arange(h)
    cols = np.rint(line.x_at(ys)).astype(int)[:, None] + np.arange(-r, r + 1)[None, :]
    vals = np.where((cols >= 0) & (cols < w), prob[ys[:, None], np.clip(cols, 0, w - 1)] > p.mask_threshold, 0)
    mass = vals.sum(1)
    keep = mass > 0.5
    if keep.sum() < 8 or vp[1] > 0.2 * h:
        return line
    cx = (vals * cols).sum(1)[keep] / mass[keep]
    wk, dy = np.minimum(mass[keep], 2 * r), ys[keep] - vp[1]
    a = np.sum(wk * (cx - vp[0]) * dy) / np.sum(wk * dy * dy)
    return RowLine(vp[0] - a * vp[1], vp[0] + a * (h - 1 - vp[1]), w, h, line.confidence, line.anchor_fallback, True)


def ground_line(det: CropRowDetector, prob: np.ndarray, w: int, h: int) -> RowLine | None:
    """The ground curve of ``locate`` projected back into the image and fitted by a straight line."""
    d = det.locate(prob, (w, h))
    if d.ground is None:
        return d.line
    g, cam = d.ground, det.camera_for(w, h)
    xs = np.linspace(max(g.near, 1.5), min(g.far, 8.0), 20)
    u, v = cam.ground_to_pixel(xs, g.y_at(xs))
    a, b = np.polyfit(v, u, 1)
    return RowLine(b, a * (h - 1) + b, w, h, d.line.confidence, False)


def frames(det: CropRowDetector, folder: Path, upright_only: bool) -> list[dict]:
    out = []
    for img_p, lab_p in tqdm(list_pairs(folder), desc=folder.name, unit="img"):
        rgb = read_rgb(img_p)
        h, w = rgb.shape[:2]
        truth = central_row_from_label(read_label(lab_p))
        if truth is None or (upright_only and abs(truth.theta_deg) >= 20):
            continue
        truth = truth.scaled(w, h)
        out.append(dict(name=img_p.stem, prob=det.segment(rgb), w=w, h=h, truth=truth,
                        cats=("all",) + auto_categories(rgb, truth)))
    return out


def report(split: str, name: str, lines: list, recs: list[dict]) -> None:
    errs = [line_error(r["name"], None if ln is None else ln.scaled(r["w"], r["h"]), r["truth"], r["cats"])
            for ln, r in zip(lines, recs)]
    s, cats = summarise(errs), by_category(errs)
    worst = max((v["dtheta_mean_deg"], k) for k, v in cats.items() if v["dtheta_mean_deg"] is not None)
    print(f"{split:5s} {name:28s} {s['dtheta_mean_deg']:.2f}° {s['dlx2_mean_px']:.2f} px "
          f"detection {s['detection_rate']:.3f}, worst {worst[1]} {worst[0]:.2f}°", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--model", default=None)
    args = ap.parse_args()
    det = CropRowDetector(args.model, threads=1)
    for split in ("test", "train"):
        recs = frames(det, args.data / split, upright_only=split == "train")
        for name, kw in TSM_VARIANTS.items():
            report(split, name, [triangle_scan(r["prob"], replace(TSMParams(), **kw)) for r in recs], recs)
        base = [triangle_scan(r["prob"], TSMParams()) for r in recs]
        report(split, "through the vanishing point", [
            ln if ln is None or (vp := vanishing_point(r["prob"])) is None
            else through_vanishing_point(r["prob"], ln, vp, TSMParams()) for ln, r in zip(base, recs)], recs)
        report(split, "ground curve back in image", [ground_line(det, r["prob"], r["w"], r["h"]) for r in recs], recs)


if __name__ == "__main__":
    main()
