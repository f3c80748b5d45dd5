"""The node's path from a 1280×720 JPEG to the line (``croprow bench perception``'s end to end: decode at
the reduced scale, resize + normalise, U-Net, everything after) of an older checkout against this one,
interleaved frame by frame (the order alternating), in one process — a comparison that holds on a host
whose speed drifts (session 20).

    git worktree add /tmp/croprow_base 5691c7b
    python docs/results/perception_v2/exact_rewrites/end_to_end_ab.py --base /tmp/croprow_base [--model M]

Prints, for 2 and 1 threads, each checkout's median (ms), the median of the per-frame ratios, and
whether the two found the same line, curve, row end and spacing.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np
import torch

from croprow_msgs_py.codec import decode_compressed
from croprow_perception.bench import bench_jpeg
from croprow_perception.detector import CropRowDetector

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from ab import base_package, interleaved_ms  # noqa: E402


def _answer(d) -> tuple:
    g, e = d.ground, d.row_end
    return (d.line.lx1, d.line.lx2, d.line.confidence, g.offset, g.heading, g.curvature, g.confidence,
            d.curve_px, None if e is None else (e.distance, e.confidence), d.row_spacing)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, required=True, help="an older checkout (git worktree)")
    ap.add_argument("--model", default=None, help="a shipped model's file name (default: the default)")
    ap.add_argument("--frames", type=int, default=300)
    args = ap.parse_args()
    (base,) = base_package(args.base, "detector")
    data = bench_jpeg()
    dets = {"base": base.CropRowDetector(args.model), "this checkout": CropRowDetector(args.model)}

    def path(det):
        img, size = decode_compressed(data, "jpeg", det.size)
        return det.detect(img, size=size)

    same = _answer(path(dets["base"])) == _answer(path(dets["this checkout"]))
    print(f"model {args.model or 'default'}; the same answer: {same}")
    print("| threads | base (ms) | this checkout (ms) | per-frame ratio |\n|---|---|---|---|")
    for threads in (2, 1):
        torch.set_num_threads(threads)
        cv2.setNumThreads(threads)
        a, b = interleaved_ms(lambda: path(dets["base"]), lambda: path(dets["this checkout"]), args.frames)
        print(f"| {threads} | {np.median(a):.2f} | {np.median(b):.2f} | {np.median(b / a):.3f} |")


if __name__ == "__main__":
    main()
