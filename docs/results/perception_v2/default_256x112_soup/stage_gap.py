"""Whether the node's path loses time between its stages (session 19): each stage of the default's path
from a 1280x720 JPEG (decode at the reduced scale, resize + normalise, U-Net, everything after) timed
inside the chain and alone, interleaved, 150 frames; medians in ms.

    python docs/results/perception_v2/default_256x112_soup/stage_gap.py [THREADS]
"""
from __future__ import annotations

import sys
import time

import cv2
import numpy as np
import torch

from croprow_msgs_py.codec import decode_compressed
from croprow_perception.bench import bench_jpeg
from croprow_perception.detector import CropRowDetector


def main(threads: int) -> None:
    torch.set_num_threads(threads)
    cv2.setNumThreads(threads)
    data = bench_jpeg()
    det = CropRowDetector(None)
    rgb, size = decode_compressed(data, "jpeg", det.size)
    x = det.prepare(rgb)
    prob = det.infer(x)

    def chain() -> np.ndarray:
        t = [time.perf_counter()]
        img, sz = decode_compressed(data, "jpeg", det.size)
        t.append(time.perf_counter())
        xx = det.prepare(img)
        t.append(time.perf_counter())
        p = det.infer(xx)
        t.append(time.perf_counter())
        det.locate(p, sz)
        t.append(time.perf_counter())
        return np.diff(t) * 1000

    alone = {"decode": lambda: decode_compressed(data, "jpeg", det.size), "prepare": lambda: det.prepare(rgb),
             "infer": lambda: det.infer(x), "locate": lambda: det.locate(prob, size)}
    for _ in range(10):
        chain()
        for f in alone.values():
            f()
    inside, apart = [], {k: [] for k in alone}
    for _ in range(150):
        inside.append(chain())
        for k, f in alone.items():
            t0 = time.perf_counter()
            f()
            apart[k].append((time.perf_counter() - t0) * 1000)
    inside = np.array(inside)
    print(f"threads {threads}: the chain {np.median(inside.sum(1)):.2f} ms")
    for j, k in enumerate(alone):
        print(f"  {k:8s} in the chain {np.median(inside[:, j]):6.2f}   alone {np.median(apart[k]):6.2f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 2)
