"""Session 13's probe before any training: the 192 px network (fully convolutional) fed CRDLD test frames
resized to other input shapes, scored as ``croprow eval`` scores them (lines in the 512x512 frame).

    python docs/results/perception_v2/wide_input/untrained_wide.py --model croprow_unet_192.pt \
        --data ../shared/data/crdld_v1 --shape 192x192 --shape 224x160 --shape 256x144

Measured: 192x192 1.13° / 8.14 px; 224x160 1.07° / 7.83; 256x144 1.09° / 7.91 (heading > 5° 1.41, 1.46,
1.57°). A 16:9 frame squeezed to a square loses width; the row's position is read across the width.

Session 15, the shipped 224x160 network (``--model croprow_unet_224x160.pt``), test split: 224x160
1.05° / 7.54 px (heading > 5° 1.47°); 240x128 1.02 / 7.47 (1.49); 240x144 1.04 / 7.48 (1.55); 256x144 1.04 /
7.45 (1.51); 256x160 1.05 / 7.46 (1.50); 272x144 1.06 / 7.51 (1.51); 224x128 1.07 / 7.68 (1.50); 256x128 1.04 /
7.49 (1.52); 256x112 1.07 / 7.74 (1.46); 288x112 1.10 / 8.22 (1.91); 320x96 1.70 / 14.09 (2.35).
``--split train`` (upright frames): 224x160 1.49° / 12.12 px (heading > 5° 2.25°); 240x128 1.49 / 11.50
(2.43); 240x144 1.41 / 10.45 (1.98); 256x144 1.46 / 11.16 (2.18) — 240x128's lead on the test split
is not there on the train frames' headings.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import torch
from tqdm import tqdm

from croprow_perception.categories import auto_categories
from croprow_perception.dataset import list_pairs, read_label, read_rgb
from croprow_perception.detector import CropRowDetector
from croprow_perception.groundtruth import central_row_from_label
from croprow_perception.metrics import by_category, line_error, summarise
from croprow_perception.model_io import to_input


class ShapedDetector(CropRowDetector):
    """The detector with its network fed another input shape (width, height) than it was made for."""

    def __init__(self, model: str, shape: tuple[int, int]) -> None:
        self.shape = shape
        super().__init__(model, threads=2)

    def prepare(self, rgb):
        small = cv2.resize(rgb, self.shape, interpolation=cv2.INTER_AREA)
        return to_input(small, channels_last=True).to(memory_format=torch.channels_last)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="CRDLD folder with test/")
    ap.add_argument("--model", default="croprow_unet_192.pt")
    ap.add_argument("--shape", action="append", required=True, help="WxH, repeat")
    ap.add_argument("--split", choices=("test", "train"), default="test",
                    help="train: its upright frames (labelled central row within 20° of vertical), a second set "
                         "on which no shape was chosen")
    args = ap.parse_args()
    for text in args.shape:
        w, h = (int(v) for v in text.split("x"))
        det = ShapedDetector(args.model, (w, h))
        errs = []
        for img_p, lab_p in tqdm(list_pairs(args.data / args.split), file=sys.stderr, desc=text):
            rgb = read_rgb(img_p)
            truth = central_row_from_label(read_label(lab_p))
            if truth is None or (args.split == "train" and abs(truth.theta_deg) >= 20):
                continue
            truth = truth.scaled(rgb.shape[1], rgb.shape[0])
            errs.append(line_error(img_p.stem, det.detect(rgb).line, truth, ("all",) + auto_categories(rgb, truth)))
        s, cats = summarise(errs), by_category(errs)
        print(f"{args.split} {text}: {s['dtheta_mean_deg']:.2f}° / {s['dlx2_mean_px']:.2f} px, "
              f"detected {s['detection_rate']:.1%}; "
              + ", ".join(f"{k.removeprefix('auto: ')} {v['dtheta_mean_deg']:.2f}°" for k, v in cats.items()))


if __name__ == "__main__":
    main()
