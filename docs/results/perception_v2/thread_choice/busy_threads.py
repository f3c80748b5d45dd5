"""Session 21: the node's path (1280x720 JPEG → line) with other processes keeping the cores busy — the
network on 1 thread, on 2, and on the count ``adaptive_threads`` chooses (at most 2).

    python docs/results/perception_v2/thread_choice/busy_threads.py [--frames 160] [--busy 0 --busy 1 --busy 2]

For each load (that many ``while True: pass`` processes beside it) the three run in turn, twice, in
blocks of ``--frames`` frames; the adaptive detector keeps its state from block to block as a running node
would. Prints the median and p90 ms a frame of each, and for the adaptive one the share of passes it ran
on one thread.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import time

import numpy as np
import torch

from croprow_msgs_py.codec import decode_compressed
from croprow_perception.bench import bench_jpeg
from croprow_perception.detector import CropRowDetector


def block(det: CropRowDetector, data: bytes, frames: int, threads: int | None) -> tuple[list[float], list[int]]:
    """ms per frame of ``frames`` frames, and the thread count each network pass ran with."""
    if threads:
        torch.set_num_threads(threads)
    times, used = [], []
    for _ in range(frames):
        t0 = time.perf_counter()
        rgb, size = decode_compressed(data, "jpeg", det.size)
        det.detect(rgb, size=size)
        times.append((time.perf_counter() - t0) * 1000)
        used.append(torch.get_num_threads())
    return times, used


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=160)
    ap.add_argument("--busy", type=int, action="append", help="processes beside it; repeat (default 0, 1, 2)")
    args = ap.parse_args()
    data = bench_jpeg()
    modes = {"1 thread": (CropRowDetector(threads=1), 1), "2 threads": (CropRowDetector(threads=2), 2),
             "adaptive (≤ 2)": (CropRowDetector(threads=2, adaptive_threads=True), None)}
    print("| processes beside it | network threads | median ms a frame | p90 | passes on 1 thread |")
    print("|---|---|---|---|---|")
    for busy in args.busy or [0, 1, 2]:
        spin = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(busy)]
        try:
            time.sleep(1.0)
            got = {name: ([], []) for name in modes}
            for rnd in range(2):
                for name in (list(modes) if rnd == 0 else list(modes)[::-1]):
                    det, threads = modes[name]
                    t, u = block(det, data, args.frames, threads)
                    got[name][0].extend(t)
                    got[name][1].extend(u)
        finally:
            for p in spin:
                p.kill()
        for name, (t, u) in got.items():
            print(f"| {busy} | {name} | {np.median(t):.1f} | {np.percentile(t, 90):.1f} | "
                  f"{np.mean(np.array(u) == 1):.0%} |", flush=True)


if __name__ == "__main__":
    main()
