"""Why a stage costs more in the chain than in a tight loop of itself (session 20): the U-Net and
everything after it timed right after another call of their own ("warm") and after other work — a
JPEG decode, a 4 ms sleep, a 4 ms spin, an 8 MB sweep of memory, the other stage — interleaved, 200
rounds; medians in ms, the default model.

    python docs/results/perception_v2/exact_rewrites/cold_stages.py [THREADS]
"""
from __future__ import annotations

import sys
import time

import cv2
import numpy as np
import torch

from croprow_perception.bench import bench_jpeg, path_stages


def _spin(ms: float) -> None:
    t = time.perf_counter()
    while time.perf_counter() - t < ms / 1000:
        pass


def main(threads: int) -> None:
    torch.set_num_threads(threads)
    cv2.setNumThreads(threads)
    _, stage = path_stages(None, bench_jpeg())  # the bench's own callables, the default model
    junk = np.ones(8_000_000, np.uint8)
    before = {"warm": lambda: None, "after a decode": stage["decode"],
              "after a 4 ms sleep": lambda: time.sleep(0.004), "after a 4 ms spin": lambda: _spin(4),
              "after an 8 MB sweep": junk.sum, "after the U-Net": stage["unet"], "after the rest": stage["after_unet"]}
    stages = {"U-Net": stage["unet"], "after the U-Net": stage["after_unet"]}
    print(f"threads {threads}\n| stage | " + " | ".join(before) + " |\n" + "|---" * (len(before) + 1) + "|")
    for name, run in stages.items():
        times = {k: [] for k in before}
        for _ in range(200):
            for k, f in before.items():
                f()
                t0 = time.perf_counter()
                run()
                times[k].append((time.perf_counter() - t0) * 1000)
        print(f"| {name} | " + " | ".join(f"{np.median(v[20:]):.2f}" for v in times.values()) + " |")

if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 2)
