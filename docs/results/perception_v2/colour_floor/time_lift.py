"""What ``colour.lift_colour`` costs on a 256×112 input, 1 and 2 torch threads: a frame with colour (the
check only) and a pale one (lifted). Session 23: 0.13 ms and 0.64–0.93 ms (medians of 1000 calls).

    python docs/results/perception_v2/colour_floor/time_lift.py
"""
from __future__ import annotations

import time

import numpy as np
import torch

from croprow_perception.colour import lift_colour
from croprow_perception.model_io import to_input


def main() -> None:
    rng = np.random.default_rng(0)
    rich = to_input(rng.integers(0, 255, (112, 256, 3), dtype=np.uint8), channels_last=True)
    grey = rng.integers(60, 200, (112, 256, 1))
    pale = np.clip(grey + rng.integers(-1, 2, (112, 256, 3)), 0, 255).astype(np.uint8)
    for name, x in (("with colour (passed on)", rich), ("pale (lifted)", to_input(pale, channels_last=True))):
        for threads in (1, 2):
            torch.set_num_threads(threads)
            for _ in range(50):
                lift_colour(x)
            times = []
            for _ in range(1000):
                t0 = time.perf_counter()
                lift_colour(x)
                times.append(time.perf_counter() - t0)
            print(f"{name}, {threads} thread(s): median {np.median(times) * 1e3:.3f} ms, "
                  f"p90 {np.percentile(times, 90) * 1e3:.3f}")


if __name__ == "__main__":
    main()
