"""Session 13: does a 4:3 camera (e.g. the D435i at 640x480) lose accuracy? The network was trained on
16:9 frames squeezed to a square (CRDLD) and on square crops of them; a 4:3 frame squeezed to a square
is between the two.

    python docs/results/perception_v2/camera_aspect.py --data ../shared/data/crdld_v1

Each CRDLD test frame (a 16:9 frame squeezed to 512x512) is stretched back to 910x512; from that, the
central 4:3 window (683x512), and that window's lower 16:9 part (683x384, what cropping a 4:3 frame to
the training aspect would give). Each goes through ``detect`` as a camera frame of its size; its line
is carried back into the 910x512 frame (extended over the whole height) and, like the labelled row of
the whole frame, squeezed to 512x512: every variant is scored against the same line in the same pixels
as ``croprow eval``. (Scored in each window's own pixels squeezed to a square, a 4:3 frame's errors
would look 1.33x larger for the same error on the ground: its squeeze is 1.33, the 16:9 one's 1.78.)
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from croprow_perception.dataset import list_pairs, read_label, read_rgb
from croprow_perception.detector import CropRowDetector
from croprow_perception.groundtruth import central_row_from_label
from croprow_perception.metrics import line_error, summarise
from croprow_perception.tsm import RowLine

WIDE = 910  # 512 px high at 16:9
X0 = (WIDE - 683) // 2
VARIANTS = {"16:9, 910x512": (0, 0, WIDE, 512), "4:3, 683x512": (X0, 0, 683, 512),
            "4:3 cut to 16:9, 683x384 (lower part)": (X0, 128, 683, 384)}  # x0, y0, width, height


def in_whole_frame(line: RowLine, x0: int, y0: int) -> RowLine:
    """A window's line (its top and bottom x) as the line of the 910x512 frame it was cut from."""
    slope = (line.lx2 - line.lx1) / (line.height - 1)
    top = x0 + line.lx1 - slope * y0
    return replace(line, lx1=top, lx2=top + slope * 511, width=WIDE, height=512)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="CRDLD folder with test/")
    ap.add_argument("--model", default=None, help="checkpoint (default: the shipped default)")
    args = ap.parse_args()
    det = CropRowDetector(args.model, threads=2)
    errors: dict[str, list] = {k: [] for k in VARIANTS}
    for img_p, lab_p in tqdm(list_pairs(args.data / "test"), file=sys.stderr):
        rgb = cv2.resize(read_rgb(img_p), (WIDE, 512), interpolation=cv2.INTER_LINEAR)
        truth = central_row_from_label(read_label(lab_p)).scaled(512, 512)
        for name, (x0, y0, w, h) in VARIANTS.items():
            line = det.detect(np.ascontiguousarray(rgb[y0:y0 + h, x0:x0 + w])).line
            line = line and in_whole_frame(line, x0, y0).scaled(512, 512)
            errors[name].append(line_error(img_p.stem, line, truth))
    for name, errs in errors.items():
        s = summarise(errs)
        print(f"{name}: {s['dtheta_mean_deg']:.2f} deg / {s['dlx2_mean_px']:.2f} px at 512x512, "
              f"detected {s['detection_rate']:.1%}")


if __name__ == "__main__":
    main()
