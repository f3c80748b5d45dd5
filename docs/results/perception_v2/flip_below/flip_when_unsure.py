"""The mirror pass only where the default line is unsure. ``network.flip_average``
runs every frame twice (1.4x the frame's time); if its gain sits in the frames whose default line has a low
confidence, the second pass on those alone keeps the median frame at one pass. For each frame: the default
line, its confidence (``line_support``), and the flip-averaged line; then, for confidence thresholds chosen
as quantiles of the *train* split's upright frames, the mean errors on each set when the frames under the
threshold take the averaged line.

    python docs/results/perception_v2/flip_below/flip_when_unsure.py --data ../shared/data/crdld_v1
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from croprow_perception.detector import CropRowDetector, DetectorConfig
from croprow_perception.evaluation.evaluate import labelled_frames
from croprow_perception.evaluation.metrics import line_error


@torch.inference_mode()
def frames(det: CropRowDetector, folder: Path, upright_only: bool) -> np.ndarray:
    """(confidence, default Δθ, ΔLx2, averaged Δθ, ΔLx2) per frame."""
    out = []
    for _, rgb, truth in labelled_frames(folder, desc=folder.name):
        if upright_only and abs(truth.theta_deg) > 20:
            continue
        x = det.prepare(rgb)
        both = torch.sigmoid(det.model(torch.cat([x, x.flip(3)]).contiguous(memory_format=torch.channels_last)))
        a = both[0, 0].numpy()
        avg = np.ascontiguousarray((both[0, 0] + both[1, 0].flip(1)).numpy() * 0.5)
        size = (rgb.shape[1], rgb.shape[0])
        da, dm = det.locate(a, size), det.locate(avg, size)
        ea, em = line_error("x", da.line, truth), line_error("x", dm.line, truth)
        conf = da.line.confidence if da.line is not None else 0.0
        big = 90.0, 1e3  # an undetected frame counted as a large error (none in these sets so far)
        out.append((conf, ea.dtheta_deg if ea.dtheta_deg is not None else big[0],
                    ea.dlx2_px if ea.dlx2_px is not None else big[1],
                    em.dtheta_deg if em.dtheta_deg is not None else big[0],
                    em.dlx2_px if em.dlx2_px is not None else big[1]))
    return np.array(out)


def table(name: str, f: np.ndarray, thresholds: list[tuple[float, float]]) -> None:
    print(f"\n{name} ({len(f)} frames): default {f[:, 1].mean():.3f}° / {f[:, 2].mean():.2f} px, "
          f"averaged {f[:, 3].mean():.3f}° / {f[:, 4].mean():.2f} px")
    print("train quantile | threshold | share of frames twice | Δθ ° | ΔLx2 px")
    for q, t in thresholds:
        twice = f[:, 0] < t
        th = np.where(twice, f[:, 3], f[:, 1]).mean()
        lx = np.where(twice, f[:, 4], f[:, 2]).mean()
        print(f"{q:.2f} | {t:.3f} | {twice.mean() * 100:.1f} % | {th:.3f} | {lx:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="CRDLD folder with train/ and test/")
    ap.add_argument("--save", type=Path, default=None, help="the per-frame numbers as .npz")
    args = ap.parse_args()
    det = CropRowDetector(DetectorConfig(threads=2))
    train = frames(det, args.data / "train", True)
    test = frames(det, args.data / "test", False)
    if args.save:
        np.savez(args.save, train=train, test=test)
    qs = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 1.0]
    thresholds = [(q, float(np.quantile(train[:, 0], q)) if q < 1 else 2.0) for q in qs]
    table("train, upright", train, thresholds)
    table("test", test, thresholds)


if __name__ == "__main__":
    main()
