"""The network's input resize of an older checkout against this one (session 20): the same numbers to
the bit, and the time, interleaved call by call (the order alternating), one thread.

    git worktree add /tmp/croprow_base 5691c7b
    python docs/results/perception_v2/exact_rewrites/resize_ab.py --base /tmp/croprow_base

Frames: the benchmark's synthetic field decoded from a 1280×720 JPEG at 1/4 and 1/2 scale, and a CRDLD
sized square, each to the three shipped non-square inputs and 192². Prints the medians (ms).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from croprow_perception import kernels
from croprow_perception.detector import MEAN, STD
from croprow_perception.synthetic import field_image

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from ab import base_package, interleaved_ms  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, required=True, help="an older checkout (git worktree)")
    ap.add_argument("--calls", type=int, default=1000)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    (base,) = base_package(args.base, "kernels")
    frame = cv2.resize(field_image(), (1280, 720))
    frames = {"320x180": cv2.resize(frame, (320, 180), interpolation=cv2.INTER_AREA),
              "640x360": cv2.resize(frame, (640, 360), interpolation=cv2.INTER_AREA),
              "512x512": cv2.resize(frame, (512, 512), interpolation=cv2.INTER_AREA)}
    print("| frame | input | base (ms) | this checkout (ms) | ratio | equal to the bit |\n|---|---|---|---|---|---|")
    for name, rgb in frames.items():
        for size in ((256, 112), (224, 160), (192, 192)):
            old = lambda rgb=rgb, size=size: base.area_resize_normalised(rgb, *size, MEAN, STD)  # noqa: E731
            new = lambda rgb=rgb, size=size: kernels.area_resize_normalised(rgb, *size, MEAN, STD)  # noqa: E731
            same = np.array_equal(old().view(np.uint32), new().view(np.uint32))
            a, b = (float(np.median(t)) for t in interleaved_ms(old, new, args.calls))
            print(f"| {name} | {size[0]}x{size[1]} | {a:.3f} | {b:.3f} | {b / a:.2f} | {same} |")


if __name__ == "__main__":
    main()
