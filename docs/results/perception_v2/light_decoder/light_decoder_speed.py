"""Session 17: the forward pass of the default network against the same widths with a light decoder
(``unet.UNetConfig.decoder``), as the detector runs them (``InferenceUNet``: folded, channels-last).

    python docs/results/perception_v2/light_decoder/light_decoder_speed.py [--threads 2] [--calls 300]

It needs the light decoder's code, which was reverted (5420be3, 8c7b107): run it in a worktree of commit
03b3142 (``git worktree add /tmp/light 03b3142``, then this command from there).

The light networks carry random weights (their time does not depend on them); all called in turn,
the order alternating, in one process. Prints each network's median ms and its ratio to the default.
"""
from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np
import torch

from croprow_perception.model_io import load_checkpoint
from croprow_perception.unet import DECODERS, InferenceUNet, UNet


def interleaved(fns: list, x: torch.Tensor, calls: int) -> list[float]:
    """Median ms of each ``fn(x)``, called in turn, the order alternating call by call."""
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(20):
        for f in fns:
            f(x)
    for i in range(calls):
        order = range(len(fns)) if i % 2 == 0 else reversed(range(len(fns)))
        for k in order:
            t0 = time.perf_counter()
            fns[k](x)
            times[k].append(time.perf_counter() - t0)
    return [float(np.median(t)) * 1e3 for t in times]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--calls", type=int, default=300)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    default, _ = load_checkpoint("croprow_unet_224x160.pt")
    nets = {"concat (the default)": InferenceUNet(default)}
    for decoder in DECODERS[1:]:
        nets[decoder] = InferenceUNet(UNet(replace(default.config, decoder=decoder)).eval())
    h, w = default.config.input_shape
    x = torch.randn(1, 3, h, w).to(memory_format=torch.channels_last)
    with torch.inference_mode():
        ms = interleaved(list(nets.values()), x, args.calls)
    print(f"| decoder | ms ({args.threads} threads) | ratio |\n|---|---|---|")
    for name, t in zip(nets, ms):
        print(f"| {name} | {t:.2f} | {t / ms[0]:.2f} |")


if __name__ == "__main__":
    main()
