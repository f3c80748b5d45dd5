"""A colour-cast correction (not in the detector) and the blue floor it measures. Each frame's cast is the mean
colour of the network's input on ``colour.relative_chroma``'s grid as ln(R/G), ln(B/G); a frame is moved to within
0.03 of the nearest training frame's cast (``nn``: CRDLD train and the step-2 sim frames) or to CRDLD train's
median cast (``greyworld``), its channels scaled by gains whose mean is 1, after the colour lift.

    python docs/results/perception_v2/line_confidence/cast_correction.py --variant nn        # or greyworld
    python docs/results/perception_v2/line_confidence/cast_correction.py --ratios-only       # cast_ratios.txt
    python docs/results/perception_v2/line_confidence/cast_correction.py --variant blue      # cast_correction_blue.txt
    python docs/results/perception_v2/line_confidence/cast_correction.py --variant blue --eval runs/simheld7

Outputs: ``cast_ratios.txt``, ``cast_correction.txt`` (nn, greyworld), ``cast_correction_blue.txt``,
``eval_simheld7_blue.md`` (against ``eval_simheld7.md``, the default as it is).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

import croprow_perception.detector as detector_module
from croprow_perception.evaluation.corruptions import parse, white_balance
from croprow_perception.evaluation.robustness import evaluate_robustness
from croprow_perception.segmentation.colour import CHROMA_STEP, ColourParams, lift_colour
from croprow_perception.segmentation.dataset import list_pairs, read_rgb
from croprow_perception.segmentation.model_io import MEAN_T, STD_T

CONDITIONS = ["white-balance:1.4/1/0.6", "white-balance:1.15/1/0.85", "white-balance:0.8/0.95/1.3"]
NEAR = 0.03


def cast(x: torch.Tensor) -> np.ndarray:
    """ln(R/G), ln(B/G) of the grid's mean colour of a normalised input (1, 3, H, W)."""
    m = (x * STD_T + MEAN_T)[:, :, ::CHROMA_STEP, ::CHROMA_STEP].mean((2, 3))[0].double()
    return np.array([float(torch.log(m[0] / m[1])), float(torch.log(m[2] / m[1]))])


def casts(det, folder: Path, gains=None) -> np.ndarray:
    out = []
    for img_p, _ in tqdm(list_pairs(folder), desc=folder.name, leave=False):
        rgb = read_rgb(img_p)
        out.append(cast(det.prepare(rgb if gains is None else white_balance(rgb, *gains))))
    return np.array(out)


def corrected(x: torch.Tensor, target: np.ndarray) -> torch.Tensor:
    """``x`` with its cast moved to ``target`` (channel gains of mean 1)."""
    dr, db = target - cast(x)
    g = np.exp([dr, 0.0, db])
    g = torch.tensor(g / g.mean(), dtype=x.dtype).view(1, 3, 1, 1)
    out = ((x * STD_T + MEAN_T) * g).clamp_(0, 255)
    return ((out - MEAN_T) / STD_T).contiguous(memory_format=torch.channels_last)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--crdld", type=Path, default=Path("../shared/data/crdld_v1"))
    ap.add_argument("--sim", type=Path, default=Path("runs/simtrain"))
    ap.add_argument("--variant", choices=["nn", "greyworld", "blue"], default="nn")
    ap.add_argument("--eval", type=Path, default=None, help="instead of the casts: croprow eval of this folder")
    ap.add_argument("--ratios-only", action="store_true")
    ap.add_argument("--out", type=Path, default=Path("runs/cast_correction"))
    args = ap.parse_args()
    plain = detector_module.CropRowDetector(detector_module.DetectorConfig(threads=2, colour=ColourParams(floor=0.0)))
    crdld, sim = casts(plain, args.crdld / "train"), casts(plain, args.sim)
    if args.ratios_only:
        training = np.concatenate([crdld, sim])
        for name, v in [("crdld train", crdld), ("sim train", sim), ("test", casts(plain, args.crdld / "test"))] + [
                (c, casts(plain, args.crdld / "test", parse(c).params)) for c in CONDITIONS]:
            near = np.sqrt(((v[:, None] - training[None]) ** 2).sum(-1)).min(1)
            for k, label in enumerate(["ln R/G", "ln B/G"]):
                print(f"{name:26s} {label} percentiles 0/1/5/50/95/99/100: "
                      + " ".join(f"{p:+.3f}" for p in np.percentile(v[:, k], [0, 1, 5, 50, 95, 99, 100])))
            print(f"{name:26s} distance to the nearest training frame, median / p90 / max: "
                  + " / ".join(f"{p:.3f}" for p in np.percentile(near, [50, 90, 100])))
        return
    training, median = np.concatenate([crdld, sim]), np.median(crdld, 0)
    moved = []

    def fix(x: torch.Tensor) -> torch.Tensor:
        c = cast(x)
        if args.variant == "greyworld":
            target = median
        elif args.variant == "blue":  # only a frame bluer-poor than CRDLD train's first percentile, only its blue
            floor = np.percentile(crdld[:, 1], 1)
            if c[1] >= floor:
                return x
            target = np.array([c[0], floor])
        else:
            d = np.sqrt(((training - c) ** 2).sum(1))
            i = int(d.argmin())
            if d[i] < NEAR:
                return x
            target = c + (training[i] - c) * (1 - NEAR / d[i])
        moved.append(1)
        return corrected(x, target)

    detector_module.lift_colour = lambda x, floor: (lambda y, g: (fix(y), g))(*lift_colour(x, floor))
    det = detector_module.CropRowDetector(detector_module.DetectorConfig(model_path=None, threads=2))
    if args.eval is not None:
        from croprow_perception.evaluation.evaluate import evaluate_folder
        res = evaluate_folder(args.eval, args.out, det, progress=False)
        print(f"{args.variant} on {args.eval}: {len(moved)} frames moved")
        print(res["markdown"] if "markdown" in res else (args.out / "eval.md").read_text())
        return
    res = evaluate_robustness(args.crdld / "test", args.out, det, [parse(c) for c in CONDITIONS + ["saturation:0.2"]],
                              progress=False)
    print(f"{args.variant}: {len(moved)} frames moved over the clean frames and the four conditions")
    print(res["markdown"])


if __name__ == "__main__":
    with torch.inference_mode():
        main()
