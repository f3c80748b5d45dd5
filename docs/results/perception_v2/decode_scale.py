"""Session 8's experiment: does decoding a 1280x720 JPEG at 1/4 scale (320x180) instead of 1/2 (640x360)
cost accuracy? (At 1/4 the resize to the 192 px network input takes 0.3 instead of 3.6 ms here.)

    python docs/results/perception_v2/decode_scale.py --data ../shared/data/crdld_v1 [--model M]

Each CRDLD test frame is stretched to 1280x720 and JPEG encoded at quality 80 (as the stand-in driver
sends it), decoded in the DCT domain at each scale, run through the node's path (``detect`` with the
camera frame's size) and scored against its label at 512 px with the paper's metrics.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
from tqdm import tqdm

from croprow_perception.dataset import list_pairs, read_label, read_rgb
from croprow_perception.detector import CropRowDetector
from croprow_perception.groundtruth import central_row_from_label
from croprow_perception.metrics import line_error, summarise

SCALES = {2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4}
FRAME = (1280, 720)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", type=Path, required=True, help="CRDLD folder with test/")
    ap.add_argument("--model", default=None, help="checkpoint (default: the shipped default)")
    args = ap.parse_args()
    detector = CropRowDetector(args.model, threads=1)
    errors: dict[int, list] = {k: [] for k in SCALES}
    for img_p, lab_p in tqdm(list_pairs(args.data / "test"), file=sys.stderr):
        rgb = read_rgb(img_p)
        h, w = rgb.shape[:2]
        truth = central_row_from_label(read_label(lab_p)).scaled(w, h)
        frame = cv2.resize(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), FRAME, interpolation=cv2.INTER_LINEAR)
        jpeg = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, 80])[1]
        for k, flag in SCALES.items():
            small = cv2.cvtColor(cv2.imdecode(jpeg, flag), cv2.COLOR_BGR2RGB)
            line = detector.detect(small, size=FRAME).line
            errors[k].append(line_error(img_p.stem, line.scaled(w, h) if line else None, truth))
    for k, errs in errors.items():
        s = summarise(errs)
        print(f"decode 1/{k}: {s['dtheta_mean_deg']:.2f} deg / {s['dlx2_mean_px']:.2f} px, "
              f"detected {s['detection_rate']:.1%}")


if __name__ == "__main__":
    main()
