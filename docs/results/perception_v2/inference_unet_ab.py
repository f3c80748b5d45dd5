"""Session 14's measurement: the trained network folded (as the detector ran it until then) against
``unet.InferenceUNet`` (the same function in fewer passes over memory).

    python docs/results/perception_v2/inference_unet_ab.py [--threads 2] [--model M ...] [--data CRDLD]

In one process, interleaved call by call (the order alternating), 400 forward passes each on a
network-sized input, for each model; then, with ``--data``, the largest difference of the two row
probabilities and whether the thresholded masks differ on the test split's frames. Prints a table.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from croprow_perception.dataset import load_folder
from croprow_perception.model_io import load_checkpoint, to_input
from croprow_perception.unet import InferenceUNet, fuse_batchnorm


def interleaved(fa, fb, x: torch.Tensor, n: int) -> tuple[float, float]:
    """Medians (ms) of ``fa(x)`` and ``fb(x)``, called in turn."""
    ta, tb = [], []
    for _ in range(20):
        fa(x), fb(x)
    for i in range(n):
        for f, t in ((fa, ta), (fb, tb)) if i % 2 else ((fb, tb), (fa, ta)):
            t0 = time.perf_counter()
            f(x)
            t.append(time.perf_counter() - t0)
    return float(np.median(ta)) * 1e3, float(np.median(tb)) * 1e3


@torch.inference_mode()
def agreement(folded, fast, frames: list) -> tuple[float, int]:
    """Largest |Δ probability| over the frames, and the number of mask pixels (p > 0.5) that differ."""
    worst, flipped = 0.0, 0
    for s in frames:
        x = to_input(s.image[None], channels_last=True).to(memory_format=torch.channels_last)
        a, b = torch.sigmoid(folded(x)), torch.sigmoid(fast(x))
        worst = max(worst, float((a - b).abs().max()))
        flipped += int(((a > 0.5) != (b > 0.5)).sum())
    return worst, flipped


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--model", action="append", default=None)
    ap.add_argument("--data", type=Path, default=None, help="a CRDLD folder: also compare outputs on its test split")
    ap.add_argument("--calls", type=int, default=400)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print("| model | threads | folded (ms) | InferenceUNet (ms) | ratio | largest Δp | mask pixels changed |")
    print("|---|---|---|---|---|---|---|")
    for name in args.model or ["croprow_unet_224x160.pt"]:
        model, _ = load_checkpoint(name)
        fast = InferenceUNet(model)
        folded = fuse_batchnorm(model).to(memory_format=torch.channels_last)
        h, w = model.config.input_shape
        x = torch.randn(1, 3, h, w).to(memory_format=torch.channels_last)
        with torch.inference_mode():
            a, b = interleaved(folded, fast, x, args.calls)
        same = "—"
        if args.data:
            frames = load_folder(args.data / "test", (w, h), progress=False)
            worst, flipped = agreement(folded, fast, frames)
            same = f"{worst:.1e} | {flipped} of {len(frames) * h * w}"
        print(f"| {Path(name).name} | {args.threads} | {a:.2f} | {b:.2f} | {b / a:.3f} | {same} |", flush=True)


if __name__ == "__main__":
    main()
