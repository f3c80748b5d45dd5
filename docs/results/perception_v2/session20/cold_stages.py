"""Why a stage costs more in the chain than in a tight loop of itself (session 20): the U-Net and
everything after it timed right after another call of their own ("warm") and after other work — a
JPEG decode, a 4 ms sleep, a 4 ms spin, an 8 MB sweep of memory, the other stage — interleaved, 200
rounds; medians in ms, the default model.

    python docs/results/perception_v2/session20/cold_stages.py [THREADS]
"""
from __future__ import annotations

import sys
import time

import cv2
import numpy as np
import torch

from croprow_msgs_py.codec import decode_compressed
from croprow_perception.bench import JPEG_QUALITY
from croprow_perception.detector import CropRowDetector
from croprow_perception.synthetic import field_image


def _spin(ms: float) -> None:
    t = time.perf_counter()
    while time.perf_counter() - t < ms / 1000:
        pass


def main(threads: int) -> None:
    torch.set_num_threads(threads)
    cv2.setNumThreads(threads)
    frame = cv2.cvtColor(field_image(), cv2.COLOR_RGB2BGR)
    data = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])[1].tobytes()
    det = CropRowDetector(None)
    rgb, size = decode_compressed(data, "jpeg", det.size)
    x = det.prepare(rgb)
    prob = det.infer(x)
    junk = np.ones(8_000_000, np.uint8)
    before = {"warm": lambda: None, "after a decode": lambda: decode_compressed(data, "jpeg", det.size),
              "after a 4 ms sleep": lambda: time.sleep(0.004), "after a 4 ms spin": lambda: _spin(4),
              "after an 8 MB sweep": junk.sum, "after the U-Net": lambda: det.infer(x),
              "after the rest": lambda: det.locate(prob, size)}
    stages = {"U-Net": lambda: det.infer(x), "after the U-Net": lambda: det.locate(prob, size)}
    print(f"threads {threads}\n| stage | " + " | ".join(before) + " |\n" + "|---" * (len(before) + 1) + "|")
    for name, stage in stages.items():
        times = {k: [] for k in before}
        for _ in range(200):
            for k, f in before.items():
                f()
                t0 = time.perf_counter()
                stage()
                times[k].append((time.perf_counter() - t0) * 1000)
        print(f"| {name} | " + " | ".join(f"{np.median(v[20:]):.2f}" for v in times.values()) + " |")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 2)
