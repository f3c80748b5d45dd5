"""Session 12's measurement: the network's input from the compiled area resize against cv2 + to_input.

    python docs/results/perception_v2/input_resize_ab.py [--threads 2] [--model M]

In one process, interleaved call by call (the order alternating): the input alone (640×360 → the
network's size, 1000 calls each) and the node's path end to end (1280×720 JPEG q80 → decode at half
scale → input → U-Net → line, 200 frames each). Prints the medians.
"""
from __future__ import annotations

import argparse

import cv2
import numpy as np
import torch
from ab import interleaved_ms  # this folder's shared A/B helpers

from croprow_msgs_py.codec import decode_compressed
from croprow_perception.detector import CropRowDetector
from croprow_perception.model_io import to_input
from croprow_perception.synthetic import field_image


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--model", default=None)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    det = CropRowDetector(args.model)
    frame = field_image()
    data = cv2.imencode(".jpg", cv2.cvtColor(frame, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 80])[1].tobytes()
    half = cv2.resize(frame, (640, 360), interpolation=cv2.INTER_AREA)

    def with_cv2(rgb):
        return to_input(cv2.resize(rgb, det.size, interpolation=cv2.INTER_AREA), channels_last=True)

    def path(prepare):
        img, size = decode_compressed(data, "jpeg", det.size)
        det.locate(det.infer(prepare(img)), size)

    assert torch.equal(det.prepare(half), with_cv2(half))
    a, b = (float(np.median(t)) for t in interleaved_ms(lambda: det.prepare(half), lambda: with_cv2(half), 1000))
    print(f"threads {args.threads}: input 640x360 -> {det.size[0]}x{det.size[1]}: compiled {a:.3f} ms, "
          f"cv2 + to_input {b:.3f} ms")
    a, b = (float(np.median(t)) for t in interleaved_ms(lambda: path(det.prepare), lambda: path(with_cv2), 200))
    print(f"threads {args.threads}: end to end: compiled input {a:.2f} ms, cv2 input {b:.2f} ms")


if __name__ == "__main__":
    main()
