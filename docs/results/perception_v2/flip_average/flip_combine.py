"""How to combine the two maps of ``network.flip_average`` — the mean of the two
probabilities (what the detector does), or of the two logits (the sigmoid of their mean) — scored as
``croprow eval`` scores the lines, on CRDLD test, its train split's upright frames, a rendered set, and the
test frames under the two camera faults where the option scored worse than the default (JPEG q15,
saturation 0.2); the network alone beside them.

    python docs/results/perception_v2/flip_average/flip_combine.py --data ../shared/data/crdld_v1 [--sim runs/simheld7]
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

WAYS = ("alone", "mean of probabilities", "mean of logits")


@torch.inference_mode()
def maps(det: CropRowDetector, rgb: np.ndarray) -> dict[str, np.ndarray]:
    x = det.prepare(rgb)
    logits = det.model(torch.cat([x, x.flip(3)]).contiguous(memory_format=torch.channels_last))[:, 0]
    a, b = logits[0], logits[1].flip(1)
    return {"alone": torch.sigmoid(a).numpy(),
            "mean of probabilities": ((torch.sigmoid(a) + torch.sigmoid(b)) / 2).numpy(),
            "mean of logits": torch.sigmoid((a + b) / 2).numpy()}


def score(det: CropRowDetector, folder: Path, name: str, upright_only: bool = False, fault=None) -> None:
    errs: dict[str, list[tuple[float, float]]] = {w: [] for w in WAYS}
    for _, rgb, truth in labelled_frames(folder, desc=name):
        if upright_only and abs(truth.theta_deg) > 20:
            continue
        frame = fault(rgb) if fault else rgb
        for way, m in maps(det, frame).items():
            line = triangle_scan(np.ascontiguousarray(m), det.tsm)
            e = line_error("x", None if line is None else line.scaled(rgb.shape[1], rgb.shape[0]), truth)
            errs[way].append((e.dtheta_deg, e.dlx2_px) if e.detected else (np.nan, np.nan))
    for way in WAYS:
        v = np.array(errs[way])
        found = ~np.isnan(v[:, 0])
        print(f"{name}: {way:22s} {100 * found.mean():.1f} % {np.nanmean(v[:, 0]):.3f}° / {np.nanmean(v[:, 1]):.2f} px")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="CRDLD folder with train/ and test/")
    ap.add_argument("--sim", type=Path, default=None, help="a rendered labelled set too")
    args = ap.parse_args()
    det = CropRowDetector(DetectorConfig(threads=2))
    score(det, args.data / "test", "test")
    score(det, args.data / "train", "train (upright)", upright_only=True)
    for spec in ("jpeg:15", "saturation:0.2"):
        score(det, args.data / "test", f"test, {spec}", fault=parse(spec))
    if args.sim:
        score(det, args.sim, args.sim.name)


if __name__ == "__main__":
    main()
