"""Cache the default network's row maps (the frame's and its mirror image's) for the sets the tail is
decided on, so that every line-finding variant is scored on the same maps.

    python docs/results/tail/maps.py --crdld ../shared/data/crdld_v1 --sim runs/simheld \
        --unlabelled ../shared/data/crdld_v2_unlabelled --every 4 --out runs/tail_maps

Sets: ``val`` — the split manifest's validation frames of CRDLD train (whole frames), never the test split;
``valcrops`` — the upright crops among the validation views;
``sim`` — rendered frames with labels that no model was trained on (``croprow sim dataset --frames 400 --vary
--seed 7 --set field.row_extension=0 --out runs/simheld``); ``v2`` — CRDLD v2's unlabelled frames (no
truth: what the lines look like; every fourth frame).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from tqdm import tqdm

from croprow_perception.detector import CropRowDetector, DetectorConfig
from croprow_perception.evaluation.groundtruth import central_row_from_label
from croprow_perception.segmentation.dataset import list_pairs, read_label, read_rgb
from croprow_perception.segmentation.splits import UPRIGHT_DEG, list_images, split_stems


def frames(folder: Path, keep=None, labelled=True, every: int = 1):
    if not labelled:
        for p in list_images(folder / "image")[::every]:
            yield p.stem, read_rgb(p), None
        return
    for img_p, lab_p in list_pairs(folder, keep):
        truth = central_row_from_label(read_label(lab_p))
        if truth is None or abs(truth.theta_deg) >= UPRIGHT_DEG:
            continue
        yield img_p.stem, read_rgb(img_p), truth


def cache(det: CropRowDetector, name: str, items, out: Path) -> None:
    names, maps, mirrored, truths, sizes = [], [], [], [], []
    for stem, rgb, truth in tqdm(list(items), desc=name, unit="img", mininterval=10):
        x = det.prepare(rgb)
        names.append(stem)
        maps.append(det.infer(x).astype(np.float16))
        mirrored.append(det.infer(x, mirrored=True).astype(np.float16))
        sizes.append((rgb.shape[1], rgb.shape[0]))
        truths.append((np.nan, np.nan) if truth is None else
                      (truth.scaled(rgb.shape[1], rgb.shape[0]).lx1, truth.scaled(rgb.shape[1], rgb.shape[0]).lx2))
    np.savez_compressed(out / f"{name}.npz", names=np.array(names), maps=np.stack(maps), mirrored=np.stack(mirrored),
                        truths=np.array(truths), sizes=np.array(sizes))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--crdld", type=Path, required=True)
    ap.add_argument("--sim", type=Path, required=True)
    ap.add_argument("--unlabelled", type=Path, required=True)
    ap.add_argument("--model", default=None)
    ap.add_argument("--out", type=Path, default=Path("runs/tail_maps"))
    ap.add_argument("--every", type=int, default=1, help="every n-th unlabelled frame")
    ap.add_argument("--sets", default="val,valcrops,sim,v2", help="which sets to cache")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    det = CropRowDetector(DetectorConfig(model_path=args.model, threads=2))
    sets = args.sets.split(",")
    if "val" in sets:  # the whole frames of the validation part, as croprow eval --split val scores them
        cache(det, "val", frames(args.crdld / "train", split_stems(args.crdld / "train", "val", ("whole",))), args.out)
    if "valcrops" in sets:  # its upright 512 px crops of the 16:9 frames: more frames, closer to the row
        cache(det, "valcrops", frames(args.crdld / "train", split_stems(args.crdld / "train", "val", ("crop",))),
              args.out)
    if "sim" in sets:
        cache(det, "sim", frames(args.sim), args.out)
    if "v2" in sets:
        cache(det, "v2", frames(args.unlabelled, labelled=False, every=args.every), args.out)


if __name__ == "__main__":
    main()
