"""The node's path from a 1280×720 JPEG to the line (``croprow bench perception``'s end to end: decode at
the reduced scale, resize + normalise, U-Net, everything after) of an older checkout against this one,
interleaved frame by frame (the order alternating), in one process — a comparison that holds on a host
whose speed drifts (session 20).

    git worktree add /tmp/croprow_base 5691c7b
    python docs/results/perception_v2/session20/end_to_end_ab.py --base /tmp/croprow_base [--model M]

Prints, for 2 and 1 threads, each checkout's median (ms), the median of the per-frame ratios, and
whether the two found the same line, curve, row end and spacing.
"""
from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from croprow_msgs_py.codec import decode_compressed
from croprow_perception.bench import JPEG_QUALITY
from croprow_perception.detector import CropRowDetector
from croprow_perception.synthetic import field_image


def _base_detector(root: Path):
    pkg = root / "croprow_perception" / "croprow_perception"
    spec = importlib.util.spec_from_file_location("base_perception", pkg / "__init__.py",
                                                  submodule_search_locations=[str(pkg)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules["base_perception"] = mod
    spec.loader.exec_module(mod)
    return importlib.import_module("base_perception.detector")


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
    base = _base_detector(args.base)
    frame = field_image()
    data = cv2.imencode(".jpg", cv2.cvtColor(frame, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])[1]
    data = data.tobytes()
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
        times = {k: [] for k in dets}
        for _ in range(10):
            for det in dets.values():
                path(det)
        for i in range(args.frames):
            for k in (list(dets) if i % 2 == 0 else list(dets)[::-1]):
                t0 = time.perf_counter()
                path(dets[k])
                times[k].append((time.perf_counter() - t0) * 1000)
        a, b = (np.array(times[k]) for k in dets)
        print(f"| {threads} | {np.median(a):.2f} | {np.median(b):.2f} | {np.median(b / a):.3f} |")


if __name__ == "__main__":
    main()
