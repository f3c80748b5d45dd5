"""The network the detector runs (``unet.InferenceUNet``) of an older checkout against this one (session
20: the layers applied by plain calls, not through nn.Module's call machinery): the same logits to the
bit, and the forward pass's time, interleaved call by call (the order alternating).

    git worktree add /tmp/croprow_base 5691c7b
    python docs/results/perception_v2/exact_rewrites/plain_calls_ab.py --base /tmp/croprow_base

Random input of each shipped model's shape, channels-last, 1 and 2 threads. Prints the medians (ms).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from croprow_perception.model_io import load_checkpoint
from croprow_perception.unet import InferenceUNet

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from ab import base_package, interleaved_ms  # noqa: E402

MODELS = ("croprow_unet_256x112.pt", "croprow_unet_224x160.pt", "croprow_unet_192_strided.pt")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, required=True, help="an older checkout (git worktree)")
    ap.add_argument("--calls", type=int, default=400)
    args = ap.parse_args()
    (base,) = base_package(args.base, "unet")
    print("| model | threads | base (ms) | this checkout (ms) | ratio | logits equal to the bit |")
    print("|---|---|---|---|---|---|")
    for name in MODELS:
        model, _ = load_checkpoint(name)
        twin = base.UNet(base.UNetConfig(**vars(model.config)))
        twin.load_state_dict(model.state_dict())
        new, old = InferenceUNet(model), base.InferenceUNet(twin.eval())
        h, w = model.config.input_shape
        x = torch.randn(1, 3, h, w, generator=torch.Generator().manual_seed(0)).contiguous(
            memory_format=torch.channels_last)
        for threads in (2, 1):
            torch.set_num_threads(threads)
            with torch.inference_mode():
                same = torch.equal(old(x), new(x))
                a, b = (float(np.median(t)) for t in interleaved_ms(lambda: old(x), lambda: new(x),  # noqa: B023
                                                                  args.calls, warm=20))
            print(f"| {name} | {threads} | {a:.2f} | {b:.2f} | {b / a:.3f} | {same} |")


if __name__ == "__main__":
    main()
