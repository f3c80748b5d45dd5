"""The colour floor (``colour.COLOUR_FLOOR``): percentiles of ``colour.relative_chroma`` over training
frames as the detector prepares them for the default network (resized to its input, normalised).

    python docs/results/perception_v2/colour_floor/colour_floor.py \
        --data ../shared/data/crdld_v1/train --data runs/simtrain --data ../shared/data/crdld_v1/test

Output: ``colour_floor.txt``. The first percentile over CRDLD train + the step-2 sim frames is the floor
(its last line); the test split is printed for comparison only.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from croprow_perception.detector import CropRowDetector, DetectorConfig
from croprow_perception.segmentation.colour import ColourParams, relative_chroma
from croprow_perception.segmentation.dataset import list_pairs, read_rgb
from croprow_perception.segmentation.model_io import MEAN_T, STD_T


def chroma_of(det: CropRowDetector, folder: Path) -> np.ndarray:
    values = []
    for img_p, _ in tqdm(list_pairs(folder), desc=folder.name, unit="img"):
        x = det.prepare(read_rgb(img_p))
        values.append(float(relative_chroma(x * STD_T + MEAN_T)[0]))
    return np.array(values)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, action="append", required=True, help="folder with image/ and label/")
    ap.add_argument("--model", default=None)
    args = ap.parse_args()
    # the frames as they are
    det = CropRowDetector(DetectorConfig(model_path=args.model, threads=2, colour=ColourParams(floor=0.0)))
    pooled = []
    for folder in args.data:
        v = chroma_of(det, folder)
        if folder.name != "test":
            pooled.append(v)
        print(f"{folder}: {v.size} frames, percentiles 0/1/5/50/95/100 "
              + " ".join(f"{p:.4f}" for p in np.percentile(v, [0, 1, 5, 50, 95, 100])))
    allv = np.concatenate(pooled)
    print(f"training frames together ({allv.size}): first percentile {np.percentile(allv, 1):.4f}")


if __name__ == "__main__":
    with torch.inference_mode():
        main()
