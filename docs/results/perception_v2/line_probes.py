"""Session 12's probes: is anything left between the masks and the line, or between networks?

    python docs/results/perception_v2/line_probes.py --data ../shared/data/crdld_v1 \
        [--model croprow_unet_192.pt --model croprow_unet_192_strided.pt …] [--cache runs/probes]

Segments the test split and the train frames whose labelled central row is within 20° of vertical
once per model (cached as a pickle in ``--cache``), then prints, for both sets:

- the line from each model's masks with sub-pixel refinements (probability-weighted centroids,
  ×2 up-sampled probabilities, pixel-centre scaling) and other refinement rows (the top rows left
  out, rows weighted towards the top);
- the floor: the Triangle Scan on the labels themselves at 192 and 512 px, and the default model's
  error percentiles;
- whether the central row could be had from its neighbours: the label's own central line against
  the mean of the lines of its two neighbouring labelled rows;
- alternative confidences (the share of lower rows with mask in the band, the band's peak
  probability, the centroids' scatter) against the line score, by Spearman ρ with |Δθ|;
- the probability mean of every pair and triple of the models given (ensembles).
"""
from __future__ import annotations

import argparse
import itertools
import math
import pickle
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
from line_variants import frames, report

from croprow_perception import kernels
from croprow_perception.dataset import list_pairs, read_label
from croprow_perception.detector import CropRowDetector
from croprow_perception.groundtruth import _fit_x_of_y, central_row_from_label
from croprow_perception.metrics import confidence_report, line_error
from croprow_perception.tsm import RowLine, TSMParams, row_sums, triangle_scan

P = TSMParams()


def short(model: str) -> str:
    """A model's name in the tables: the shipped ones by what they are, others by their file."""
    stem = Path(model).stem
    return {"croprow_unet_192": "[192]", "croprow_unet_192_strided": "[strided]", "croprow_unet": "[256]"}.get(
        stem, f"[{Path(model).parent.name}/{stem}]")


def cached(model: str, data: Path, cache: Path) -> dict:
    path = cache / f"{Path(model).stem}.pkl"
    if path.is_file():
        return pickle.loads(path.read_bytes())
    det = CropRowDetector(model, threads=2)
    recs = {s: frames(det, data / s, upright_only=s == "train") for s in ("test", "train")}
    cache.mkdir(parents=True, exist_ok=True)
    path.write_bytes(pickle.dumps(recs))
    return recs


def refit(prob: np.ndarray, weights: np.ndarray, raw: RowLine) -> RowLine | None:
    """The refinement's rounds on any per-pixel weights around the unrefined Triangle Scan line."""
    h, w = prob.shape
    cs = np.zeros((h, w + 1))
    cs[:, 1:] = np.cumsum(weights, 1)
    cu = np.zeros((h, w + 1))
    cu[:, 1:] = np.cumsum(weights * np.arange(w), 1)
    r = max(2, int(round(P.refine_band * w)))
    found, top, bottom = kernels.refine_fit(cs, cu, float(raw.lx1), float(raw.lx2), r, P.refine_iterations,
                                            max(8, h // 10))
    return RowLine(top, bottom, w, h, raw.confidence, raw.anchor_fallback, True, raw.anchor_y) if found else None


def refine_rows(prob: np.ndarray, row_weight) -> RowLine | None:
    """The refinement (numpy, as the kernel) with image row y's centroid weighted ``row_weight(mass, r,
    y, h)`` instead of one vote each."""
    raw = triangle_scan(prob, replace(P, refine=False))
    csum, csum_u = row_sums(prob > P.mask_threshold)
    h, w = prob.shape
    r = max(2, int(round(P.refine_band * w)))
    top, bottom, ys = raw.lx1, raw.lx2, np.arange(h)
    for it in range(P.refine_iterations):
        c = np.clip(np.rint(top + (bottom - top) * ys / (h - 1)), -r - 1, w + r + 1).astype(int)
        lo, hi = np.clip(c - r, 0, w), np.clip(c + r + 1, 0, w)
        mass = (csum[ys, hi] - csum[ys, lo]).astype(float)
        ok = mass > 0.5
        if ok.sum() < max(8, h // 10):
            return triangle_scan(prob)
        cx, yk = (csum_u[ys, hi] - csum_u[ys, lo])[ok] / mass[ok], ys[ok]
        wt = row_weight(mass[ok], r, yk, h)
        if it > 0:
            wt = wt * (np.abs(cx - (top + (bottom - top) * yk / (h - 1))) < max(1.5, 0.5 * r))
        a, b = np.polyfit(yk, cx, 1, w=np.sqrt(wt))
        top, bottom = b, a * (h - 1) + b
    return RowLine(top, bottom, w, h, raw.confidence, raw.anchor_fallback, True, raw.anchor_y)


ROW_WEIGHTS = {
    "rows weighted by band mass, capped at 2r (sessions 7–11)": lambda m, r, y, h: np.minimum(m, 2 * r),
    "rows weighted √(capped mass)": lambda m, r, y, h: np.sqrt(np.minimum(m, 2 * r)),
    "rows weighted 1 + 3·(far)": lambda m, r, y, h: 1 + 3 * (1 - y / (h - 1)),
}


def variants(prob: np.ndarray) -> dict:
    raw = triangle_scan(prob, replace(P, refine=False))
    mask = prob > P.mask_threshold
    out = {"shipped (each image row one vote)": triangle_scan(prob)}
    for name, weigh in ROW_WEIGHTS.items():
        out[name] = refine_rows(prob, weigh)
    for name, wts in (("centroids of soft weights, ramp 0.3–0.7", np.clip((prob - 0.3) / 0.4, 0, 1)),
                      ("centroids of soft weights, ramp 0.2–0.8", np.clip((prob - 0.2) / 0.6, 0, 1)),
                      ("centroids of the probability in the mask", np.where(mask, prob, 0))):
        out[name] = refit(prob, wts.astype(np.float64), raw) or out["shipped (each image row one vote)"]
    h, w = prob.shape
    out["probabilities up-sampled ×2"] = triangle_scan(cv2.resize(prob, (2 * w, 2 * h), interpolation=cv2.INTER_LINEAR))
    for cut in (0.05, 0.1, 0.2):
        m = mask.astype(np.float64)
        m[: int(cut * h)] = 0
        out[f"refinement without the top {cut:.0%}"] = refit(prob, m, raw) or out["shipped (each image row one vote)"]
    return out


def centre_scaled(line: RowLine | None, w: int, h: int) -> RowLine | None:
    """The line in w × h pixels with pixel centres mapped ((x + 0.5)·s − 0.5) instead of x·s."""
    if line is None:
        return None
    sx, sy = w / line.width, h / line.height

    def x(y_big: float) -> float:
        return (line.x_at((y_big + 0.5) / sy - 0.5) + 0.5) * sx - 0.5

    return RowLine(x(0.0), x(h - 1.0), w, h, line.confidence, line.anchor_fallback, line.refined)


def probe_lines(name: str, recs: dict) -> None:
    for split, rs in recs.items():
        lines = [variants(r["prob"]) for r in rs]
        for v in lines[0]:
            report(split, f"{name} {v}", [ln[v] for ln in lines], rs)
        report(split, f"{name} shipped, pixel centres",
               [centre_scaled(ln["shipped (each image row one vote)"], r["w"], r["h"]) for ln, r in zip(lines, rs)], rs)


def probe_floor(data: Path, recs: dict) -> None:
    names = {r["name"]: r for r in recs["test"]}
    for size in (192, 512):
        errs = []
        for img_p, lab_p in list_pairs(data / "test"):
            r = names.get(img_p.stem)
            if r is not None:
                ln = triangle_scan(read_label(lab_p, (size, size)).astype(np.float32))
                errs.append(line_error(r["name"], None if ln is None else ln.scaled(r["w"], r["h"]), r["truth"]))
        d = np.array([e.dtheta_deg for e in errs if e.detected])
        x = np.array([e.dlx2_px for e in errs if e.detected])
        print(f"test  the labels' own masks at {size} px: {d.mean():.2f}° / {x.mean():.2f} px")
    errs = [line_error(r["name"], triangle_scan(r["prob"]).scaled(r["w"], r["h"]), r["truth"]) for r in recs["test"]]
    d = np.array([e.dtheta_deg for e in errs])
    print("test  first model, |Δθ| percentiles 50/75/90/95/100:", np.percentile(d, [50, 75, 90, 95, 100]).round(2))
    worst = np.sort(d)[::-1]
    for k in (5, 10, 20):
        mean = (d.sum() - worst[:k].sum() + k * np.median(d)) / d.size
        print(f"test  first model, the {k} worst at the median: {mean:.3f}°")


def probe_neighbours(data: Path) -> None:
    """The labelled central line against the mean of its neighbours' labelled lines."""
    for split in ("test", "train"):
        dth, dlx = [], []
        for _, lab_p in list_pairs(data / split):
            lab = read_label(lab_p)
            truth = central_row_from_label(lab)
            if truth is None or (split == "train" and abs(truth.theta_deg) >= 20):
                continue
            h, w = lab.shape
            m = (lab > 0).astype(np.uint8)
            m[: int(0.3 * h)] = 0
            n, cc, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
            lines = []
            for i in range(1, n):
                ys, xs = np.nonzero(cc == i)
                if stats[i, cv2.CC_STAT_AREA] >= 20 and np.ptp(ys) >= 0.2 * h:
                    a, b = _fit_x_of_y(ys.astype(float), xs.astype(float), max(2.0, 0.012 * w))
                    lines.append((a * (h - 1) + b, b))
            lines.sort()
            j = int(np.argmin([abs(x2 - truth.lx2) for x2, _ in lines])) if lines else -1
            if j <= 0 or j >= len(lines) - 1 or abs(lines[j][0] - truth.lx2) > 5:
                continue
            x2 = (lines[j - 1][0] + lines[j + 1][0]) / 2
            x1 = (lines[j - 1][1] + lines[j + 1][1]) / 2
            dth.append(abs(math.degrees(math.atan((x2 - x1) / h)) - truth.theta_deg))
            dlx.append(abs(x2 - truth.lx2) * 512 / w)
        print(f"{split:5s} label centre vs its neighbours' mean ({len(dth)} images with both): "
              f"{np.mean(dth):.2f}° / {np.mean(dlx):.2f} px, median {np.median(dth):.2f}° / {np.median(dlx):.2f} px")


def confidences(prob: np.ndarray) -> tuple[RowLine, dict]:
    line = triangle_scan(prob)
    h, w = prob.shape
    r = max(2, int(round(P.refine_band * w)))
    ys = np.arange(h)
    cols = np.rint([line.x_at(y) for y in ys]).astype(int)[:, None] + np.arange(-r, r + 1)[None]
    inside = (cols >= 0) & (cols < w)
    p = np.where(inside, prob[ys[:, None], cols.clip(0, w - 1)], 0.0)
    band = p > P.mask_threshold
    has = band.any(1)
    mass = band.sum(1)
    cx = (band * cols).sum(1) / np.maximum(mass, 1)
    scatter = np.abs(cx - np.array([line.x_at(y) for y in ys]))[mass > 0]
    return line, {"line score (shipped)": line.confidence, "lower half rows with mask in the band": has[h // 2:].mean(),
                  "line score × that share": line.confidence * has[h // 2:].mean(),
                  "band's peak probability, lower half": p.max(1)[h // 2:].mean(),
                  "− centroid scatter (rms)": -math.sqrt(np.mean(scatter ** 2)) if scatter.size else -99.0}


def probe_confidence(name: str, recs: dict) -> None:
    for split, rs in recs.items():
        found = [confidences(r["prob"]) for r in rs]
        errs = [line_error(r["name"], ln.scaled(r["w"], r["h"]), r["truth"]) for (ln, _), r in zip(found, rs)]
        for key in found[0][1]:
            c = confidence_report([replace(e, confidence=float(f[key])) for e, (_, f) in zip(errs, found)])
            print(f"{split:5s} {name} {key}: ρ {c['spearman_confidence_dtheta']:+.2f}, the 10 % least confident "
                  f"{c['least_confident_dtheta_mean_deg']:.2f}°, the rest {c['others_dtheta_mean_deg']:.2f}°")


def probe_ensembles(models: dict) -> None:
    def at(p: np.ndarray, shape: tuple) -> np.ndarray:
        return p if p.shape == shape else cv2.resize(p, shape[::-1], interpolation=cv2.INTER_LINEAR)

    names = list(models)
    for split in ("test", "train"):
        base = models[names[0]][split]
        shape = base[0]["prob"].shape
        for k in (2, 3):
            for combo in itertools.combinations(names, k):
                lines = [triangle_scan(np.mean([at(models[m][split][i]["prob"], shape) for m in combo], axis=0))
                         for i in range(len(base))]
                report(split, " + ".join(short(m) for m in combo), lines, base)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--model", action="append", default=None, help="repeat; the first is probed line by line")
    ap.add_argument("--cache", type=Path, default=Path("runs/probes"))
    args = ap.parse_args()
    models = {m: cached(m, args.data, args.cache) for m in (args.model or ["croprow_unet_192.pt"])}
    first = next(iter(models))
    for name, recs in models.items():
        probe_lines(short(name), recs)
    probe_floor(args.data, models[first])
    probe_neighbours(args.data)
    for name, recs in models.items():
        probe_confidence(short(name), recs)
    if len(models) > 1:
        probe_ensembles(models)


if __name__ == "__main__":
    main()
