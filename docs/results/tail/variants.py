"""Each fallback of the line finding (the wide scan, the mirror pass, the anchor fallback) scored by what it
does to the tail, on the maps ``maps.py`` cached: validation views of CRDLD train, held-out rendered
frames (both labelled) and CRDLD v2's unlabelled frames (what the lines look like: steep, at the edge).

    python docs/results/tail/variants.py --maps runs/tail_maps > docs/results/tail/variants.txt
"""
from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from croprow_perception.evaluation.metrics import line_error, summarise
from croprow_perception.rowline.tsm import RowLine, TSMParams, triangle_scan

# the line finding before these decisions (the paper's strip, a wider refinement band, every anchor-fallback
# line kept); each variant below overrides it, and "decided" is TSMParams() as it now stands, with no mirror pass
BEFORE = {"strip_scale": 0.2, "refine_band": 0.035, "fallback_min_confidence": 0.0}
# (name, TSM overrides, mirror pass below this confidence[, an anchor-fallback line below this confidence: none])
VARIANTS = [
    ("wide scan, mirror < 0.8", {}, 0.8),
    ("wide scan, no mirror", {}, 0.0),
    ("no wide scan, mirror < 0.8", {"wide_scan_below": 0.0}, 0.8),
    ("no wide scan, no mirror", {"wide_scan_below": 0.0}, 0.0),
    *[(f"wide if conf >= {c}, mirror < 0.8", {"wide_min_confidence": c}, 0.8) for c in (0.3, 0.5, 0.7)],
    *[(f"wide if conf >= {c}, no mirror", {"wide_min_confidence": c}, 0.0) for c in (0.3, 0.5, 0.7)],
    *[(f"wide if conf >= 0.5, mirror < {f}", {"wide_min_confidence": 0.5}, f) for f in (0.5, 0.6, 0.7)],
    *[(f"wide scan, no mirror, fallback anchor < {c} none", {}, 0.0, c) for c in (0.2, 0.25, 0.3, 0.4, 0.5)],
]
# the Triangle Scan's own settings, one at a time about the candidate default (wide scan, no mirror, an
# anchor-fallback line under 0.3 reported as none)
SETTINGS = [
    ("  candidate", {}, 0.0, 0.3),
    ("  strip_scale 0.25 + refine_band 0.025", {"strip_scale": 0.25, "refine_band": 0.025}, 0.0, 0.3),
    *[(f"  mask_threshold {v}", {"mask_threshold": v}, 0.0, 0.3) for v in (0.4, 0.6)],
    *[(f"  anchor_threshold {v}", {"anchor_threshold": v}, 0.0, 0.3) for v in (0.3, 0.5)],
    *[(f"  near_strip_margin {v}", {"near_strip_margin": v}, 0.0, 0.3) for v in (0.0, 0.2)],
    *[(f"  strip_scale {v}", {"strip_scale": v}, 0.0, 0.3) for v in (0.15, 0.25)],
    ("  refine off", {"refine": False}, 0.0, 0.3),
    *[(f"  refine_band {v}", {"refine_band": v}, 0.0, 0.3) for v in (0.025, 0.05)],
    *[(f"  min_confidence {v}", {"min_confidence": v}, 0.0, 0.3) for v in (0.1, 0.2)],
]


def lines(maps, mirrored, tsm: TSMParams, flip_below: float, anchor_none_below: float = 0.0):
    out = []
    for p, m in zip(maps, mirrored):
        p = p.astype(np.float32)
        ln = triangle_scan(p, tsm)
        if ln is not None and ln.confidence < flip_below:
            ln = triangle_scan((p + m.astype(np.float32)) * 0.5, tsm)
        if ln is not None and ln.anchor_fallback and ln.confidence < anchor_none_below:
            ln = None
        out.append(ln)
    return out


def score(name: str, found, data) -> str:
    errs = []
    for n, ln, t, (w, h) in zip(data["names"], found, data["truths"], data["sizes"]):
        truth = RowLine(float(t[0]), float(t[1]), int(w), int(h), 1.0, False)
        errs.append(line_error(str(n), None if ln is None else ln.scaled(int(w), int(h)), truth))
    s = summarise(errs)
    return (f"  {name:32s} {s['dtheta_mean_deg']:5.2f}° {s['dlx2_mean_px']:6.2f} px  "
            f"median {s['dtheta_median_deg']:4.2f}° {s['dlx2_median_px']:5.2f} px  "
            f"p95 {s['dtheta_p95_deg']:5.2f}° {s['dlx2_p95_px']:6.1f} px  "
            f"off row {s['off_row']:3d} ({100 * s['off_row_share']:4.1f} %)  missed {100 * s['missed_share']:.1f} %")


def looks(name: str, found, data, tsm: TSMParams) -> str:
    """Without truth: lines a forward camera's central row would not make."""
    n = len(found)
    none = sum(ln is None for ln in found)
    got = [ln for ln in found if ln is not None]
    steep = sum(abs(ln.theta_deg) > 15 for ln in got)
    edge = sum(not 0.25 <= ln.lx2 / (ln.width - 1) <= 0.75 for ln in got)
    unsure = sum(ln.confidence < 0.5 for ln in got)
    return (f"  {name:32s} no line {none:4d}  |θ| > 15° {steep:4d}  bottom outside the middle half {edge:4d}  "
            f"confidence < 0.5 {unsure:4d}  (of {n})")


def straddled(data, tsm: TSMParams = TSMParams()) -> dict:
    """The frames whose labelled central row meets the bottom edge within B..C: the robot straddles it. A
    rendered frame taken halfway between two rows has two candidate central rows, 200 px apart, and its
    label picks one; no line finding is scored on a coin toss."""
    rel = data["truths"][:, 1] / (data["sizes"][:, 0] - 1)
    keep = (rel >= tsm.begin) & (rel <= tsm.cease)
    return {k: v[keep] for k, v in data.items()}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--maps", type=Path, default=Path("runs/tail_maps"))
    args = ap.parse_args()
    for set_name in ("val", "valcrops", "sim", "sim_straddled", "v2"):
        path = args.maps / f"{set_name.split('_')[0]}.npz"
        if not path.exists():
            continue
        data = dict(np.load(path))
        if set_name == "sim_straddled":
            data = straddled(data)
        print(f"{set_name}: {len(data['names'])} frames")
        for name, over, fb, *post in VARIANTS + ([] if set_name == "v2" else SETTINGS):
            tsm = replace(TSMParams(), **{**BEFORE, **over})
            found = lines(data["maps"], data["mirrored"], tsm, fb, *post)
            print(looks(name, found, data, tsm) if set_name == "v2" else score(name, found, data))
        found = lines(data["maps"], data["mirrored"], TSMParams(), 0.0)
        print(looks("decided", found, data, TSMParams()) if set_name == "v2" else score("decided", found, data))


if __name__ == "__main__":
    main()
