"""The Triangle Scan's choice between the paper's line (anchored in the top strip) and the near strip's
(session 24): each scored on labelled folders with the choice made four ways.

    python docs/results/perception_v2/line_confidence/row_choice.py \
        --data ../shared/data/crdld_v1/test --data runs/upright --data runs/simheld7

``default``: the parameters as given (``--no-confidence`` for the choice by score alone, the rule before
session 24: the near line when its scan scores ``near_strip_margin`` 0.1 higher); ``paper`` / ``near``: one
strip only; ``by_confidence``: the finished line with the higher confidence, whatever the scores; ``either``:
the near line by score or by confidence. Output of session 24: ``row_choice.txt``, ``row_choice_eval_*.md``
(``croprow eval --baseline`` of the rule against ``--tsm-near-strip-confidence false``). Runs at commit 25daf7e,
which had the parameter ``tsm.near_strip_confidence``; reverted in the next commit: the means it moves are
carried by a few frames (upright: one frame −31.4°; rendered: swings of ±20–38° both ways).
"""
from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from croprow_perception.detector import CropRowDetector
from croprow_perception.evaluate import labelled_frames
from croprow_perception.metrics import line_error
from croprow_perception.tsm import triangle_scan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, action="append", required=True)
    args = ap.parse_args()
    det = CropRowDetector(None, threads=2)
    by_score = replace(det.tsm, near_strip_confidence=False)
    variants = {"by score (before)": by_score, "either": replace(det.tsm, near_strip_confidence=True),
                "paper": replace(det.tsm, near_strip_start=0.0),
                "near": replace(det.tsm, anchor_strip_start=det.tsm.near_strip_start, near_strip_start=0.0)}
    for folder in args.data:
        errors = {k: [] for k in [*variants, "by confidence"]}
        differ = 0
        for img_p, rgb, truth in labelled_frames(folder, progress=True):
            prob = det.segment(rgb)
            lines = {k: triangle_scan(prob, p) for k, p in variants.items()}
            found = [ln for ln in (lines["paper"], lines["near"]) if ln is not None]
            lines["by confidence"] = max(found, key=lambda ln: ln.confidence) if found else None
            a, b = lines["by score (before)"], lines["either"]
            differ += (a is None) != (b is None) or (a is not None and abs(a.lx2 - b.lx2) > 1e-9)
            for k, ln in lines.items():
                e = line_error(img_p.stem, None if ln is None else ln.scaled(rgb.shape[1], rgb.shape[0]), truth)
                errors[k].append((e.dtheta_deg, e.dlx2_px) if e.detected else (np.nan, np.nan))
        print(f"{folder}: {len(errors['paper'])} frames, the shipped rule chooses otherwise than before in {differ}")
        base = np.array(errors["by score (before)"])
        for k, v in errors.items():
            v = np.array(v)
            print(f"  {k:18s} {np.nanmean(v[:, 0]):.3f}° / {np.nanmean(v[:, 1]):.2f} px, median "
                  f"{np.nanmedian(v[:, 0]):.3f}°, detected {np.isfinite(v[:, 0]).mean():.3f}, "
                  f"Δθ smaller / larger than before on {(v[:, 0] < base[:, 0] - 1e-9).sum()} / "
                  f"{(v[:, 0] > base[:, 0] + 1e-9).sum()}")


if __name__ == "__main__":
    with torch.inference_mode():
        main()
