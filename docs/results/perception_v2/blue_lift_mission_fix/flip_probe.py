"""Is the default network symmetric, and what would averaging it with its mirror
image buy? Each network alone, fed the mirrored frame (its map mirrored back — the same function as the
network with every kernel mirrored), and the mean of the two; the networks together; the default fed
wider inputs (it is fully convolutional) alone and averaged with itself at 256×112. Scored as
``croprow eval`` scores them (lines in the 512×512 frame), on the CRDLD test split and on the train
split's upright frames (central row within 20° of vertical; the networks were trained on these, so
their errors there are low and differences small), with the median and the mean of the lower 95 %
beside the mean (a few frames whose row is lost carry much of the mean).

    python docs/results/perception_v2/blue_lift_mission_fix/flip_probe.py --data ../shared/data/crdld_v1 \
        --model croprow_unet_256x112.pt [--model runs/…/final.pt …] [--shapes]

Measured on the shipped default (``flip_probe.txt``): test 0.983° / 7.23 px alone, **mirrored 0.970° /
7.04**, the mean of the two **0.942° / 6.87 px**; 272×112 0.98° / 7.14, 288×112 0.98° / 7.14 (but 7.22
after fine-tuning at 272×112: two seeds, 4 epochs, their soup); upright train 1.357° / 10.26, with its
mirror 1.345° / 9.95 (lower 95 % 6.91 → 6.92 px: no gain on the frames it learnt). ``flip_probe.txt`` was
measured without the blue lift (``colour.blue_floor``), which no test frame is under and about 1 % of CRDLD
train's are, by its definition.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
import torch

from croprow_perception.detector import CropRowDetector, DetectorConfig
from croprow_perception.evaluation.evaluate import labelled_frames
from croprow_perception.evaluation.metrics import line_error
from croprow_perception.rowline.tsm import triangle_scan
from croprow_perception.segmentation.model_io import to_input

SHAPES = ((272, 112), (288, 112), (240, 112))


def at_shape(det: CropRowDetector, rgb: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """The network's map of ``rgb`` resized to another input ``shape``, resized back to its own size."""
    small = cv2.resize(rgb, shape, interpolation=cv2.INTER_AREA)
    prob = det.infer(to_input(small, channels_last=True).to(memory_format=torch.channels_last))
    return cv2.resize(prob, det.size, interpolation=cv2.INTER_LINEAR)


def frames(folder: Path, upright_only: bool):
    """(RGB, labelled central line) of each frame, as ``croprow eval`` reads them; upright: within 20°."""
    for _, rgb, truth in labelled_frames(folder, desc=folder.name):
        if not upright_only or abs(truth.theta_deg) <= 20:
            yield rgb, truth


def summary(maps: list[np.ndarray], truths) -> str:
    errors = [line_error("x", triangle_scan(np.ascontiguousarray(m)), t) for m, t in zip(maps, truths)]
    found = [e for e in errors if e.detected]
    th = np.array([e.dtheta_deg for e in found])
    px = np.array([e.dlx2_px for e in found])

    def lower(v: np.ndarray) -> float:
        return float(np.sort(v)[: int(len(v) * 0.95)].mean())

    return (f"{100 * len(found) / len(errors):.1f} % {th.mean():.3f}° / {px.mean():.2f} px "
            f"(median {np.median(th):.3f}° / {np.median(px):.2f}; lower 95 % {lower(th):.3f}° / {lower(px):.2f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="CRDLD folder with train/ and test/")
    ap.add_argument("--model", action="append", required=True, help="checkpoint; repeat")
    ap.add_argument("--shapes", action="store_true", help="also the first model at wider inputs")
    args = ap.parse_args()
    dets = [CropRowDetector(DetectorConfig(model_path=m, threads=2)) for m in args.model]
    for split, upright in (("test", False), ("train", True)):
        plain, mirrored, shaped, truths = [], [], [], []
        for rgb, truth in frames(args.data / split, upright):
            plain.append([d.segment(rgb) for d in dets])
            mirrored.append([d.segment(np.ascontiguousarray(rgb[:, ::-1]))[:, ::-1] for d in dets])
            if args.shapes:
                shaped.append([at_shape(dets[0], rgb, s) for s in SHAPES])
            truths.append(truth)
        for i, name in enumerate(args.model):
            print(f"{split} {name}: alone {summary([p[i] for p in plain], truths)}")
            print(f"{split} {name}: mirrored {summary([m[i] for m in mirrored], truths)}")
            both = [(p[i] + m[i]) / 2 for p, m in zip(plain, mirrored)]
            print(f"{split} {name}: with its mirror {summary(both, truths)}")
        if len(dets) > 1:
            print(f"{split} all: {summary([np.mean(p, 0) for p in plain], truths)}")
            print(f"{split} all, with mirrors: {summary([np.mean(p + m, 0) for p, m in zip(plain, mirrored)], truths)}")
        for j, (w, h) in enumerate(SHAPES if args.shapes else ()):
            print(f"{split} {args.model[0]} at {w}x{h}: {summary([s[j] for s in shaped], truths)}")
            print(f"{split} {args.model[0]} at {w}x{h} with 256x112: "
                  f"{summary([(s[j] + p[0]) / 2 for s, p in zip(shaped, plain)], truths)}")


if __name__ == "__main__":
    main()
