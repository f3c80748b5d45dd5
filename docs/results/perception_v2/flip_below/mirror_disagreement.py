"""Why the mirror image costs under heavy JPEG blocks and at saturation 0.2, and whether a gate on the mirror pass
would help. For every frame whose line is unsure (confidence < 0.8, ``network.flip_below``): the line on the
network's map alone and the line on the mean of its map and its mirror image's, their errors, and how far apart
the two lines turn. Then the errors of a few rules — the mirror pass everywhere, on the unsure frames (the
default), and on the unsure frames but keeping the first line when the averaged one turns more than a gate away
(another row, not a correction) — on the train split's upright frames, the test split, and the test split under
JPEG q15 and saturation 0.2; and every frame where the two lines turn ≥ 8° apart.

    python docs/results/perception_v2/flip_below/mirror_disagreement.py --data ../shared/data/crdld_v1
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from croprow_perception.detector import CropRowDetector, DetectorConfig
from croprow_perception.evaluation.corruptions import parse
from croprow_perception.evaluation.evaluate import labelled_frames
from croprow_perception.evaluation.metrics import line_error
from croprow_perception.rowline.tsm import triangle_scan

UNSURE = 0.8
SETS = [("train", None), ("test", None), ("test", "jpeg:15"), ("test", "saturation:0.2")]


@torch.inference_mode()
def frames(det: CropRowDetector, folder: Path, condition: str | None, upright_only: bool) -> np.ndarray:
    """Per frame: first line's confidence, |Δθ| between the two lines, errors (Δθ, ΔLx2) of each."""
    fault = parse(condition) if condition else None
    rows = []
    for _, rgb, truth in labelled_frames(folder, progress=False):
        if upright_only and abs(truth.theta_deg) > 20:
            continue
        view = fault(rgb) if fault else rgb
        x = det.prepare(view)
        a = det.infer(x)
        m = np.ascontiguousarray((a + det.infer(x, mirrored=True)) * 0.5)
        la, lm = triangle_scan(a, det.tsm), triangle_scan(m, det.tsm)
        if la is None or lm is None:
            continue
        size = (view.shape[1], view.shape[0])
        ea, em = line_error("x", la.scaled(*size), truth), line_error("x", lm.scaled(*size), truth)
        rows.append((la.confidence, abs(la.theta_deg - lm.theta_deg), ea.dtheta_deg, em.dtheta_deg,
                     ea.dlx2_px, em.dlx2_px))
    return np.array(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="CRDLD folder with train/ and test/")
    args = ap.parse_args()
    det = CropRowDetector(DetectorConfig(threads=2))
    sets = {f"{split}{' ' + c if c else ''}": frames(det, args.data / split, c, split == "train") for split, c in SETS}
    rules = {"the network alone": lambda conf, turn: conf < 0,
             "mirror pass on every frame": lambda conf, turn: conf < 2,
             f"on the unsure frames (< {UNSURE})": lambda conf, turn: conf < UNSURE}
    for gate in (5, 10):
        rules[f"unsure, gated at {gate}°"] = lambda conf, turn, g=gate: (conf < UNSURE) & (turn < g)
    print("| rule | " + " | ".join(sets) + " |\n" + "|---" * (len(sets) + 1) + "|")
    for name, use in rules.items():
        cells = []
        for f in sets.values():
            u = use(f[:, 0], f[:, 1])
            cells.append(f"{np.where(u, f[:, 3], f[:, 2]).mean():.3f}° / {np.where(u, f[:, 5], f[:, 4]).mean():.2f} px "
                         f"({100 * u.mean():.0f} %)")
        print(f"| {name} | " + " | ".join(cells) + " |")
    print("\nUnsure frames whose two lines turn ≥ 8° apart (the first line's |Δθ| → the averaged line's):")
    for name, f in sets.items():
        big = f[(f[:, 0] < UNSURE) & (f[:, 1] >= 8)]
        right = int((big[:, 3] < big[:, 2]).sum())
        print(f"- {name}: {len(big)}, the averaged line nearer the truth in {right}: "
              + ", ".join(f"{r[2]:.1f}° → {r[3]:.1f}° (conf {r[0]:.2f}, {r[1]:.0f}° apart)" for r in big))


if __name__ == "__main__":
    main()
