"""Session 13's probe before any training: the 192 px network (fully convolutional) fed CRDLD test frames
resized to other input shapes, scored as ``croprow eval`` scores them (lines in the 512x512 frame).

    python docs/results/perception_v2/wide_input/untrained_wide.py --model croprow_unet_192.pt \
        --data ../shared/data/crdld_v1 --shape 192x192 --shape 224x160 --shape 256x144

Measured: 192x192 1.13° / 8.14 px; 224x160 1.07° / 7.83; 256x144 1.09° / 7.91 (heading > 5° 1.41, 1.46,
1.57°). A 16:9 frame squeezed to a square loses width; the row's position is read across the width.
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
    args = ap.parse_args()
    for text in args.shape:
        w, h = (int(v) for v in text.split("x"))
        det = ShapedDetector(args.model, (w, h))
        errs = []
        for img_p, lab_p in tqdm(list_pairs(args.data / "test"), file=sys.stderr, desc=text):
            rgb = read_rgb(img_p)
            truth = central_row_from_label(read_label(lab_p)).scaled(rgb.shape[1], rgb.shape[0])
            errs.append(line_error(img_p.stem, det.detect(rgb).line, truth, ("all",) + auto_categories(rgb, truth)))
        s, cats = summarise(errs), by_category(errs)
        print(f"{text}: {s['dtheta_mean_deg']:.2f}° / {s['dlx2_mean_px']:.2f} px, detected {s['detection_rate']:.1%}; "
              + ", ".join(f"{k.removeprefix('auto: ')} {v['dtheta_mean_deg']:.2f}°" for k, v in cats.items()))


if __name__ == "__main__":
    main()
