"""A soup across input shapes (session 16): the U-Net is fully convolutional, so networks fine-tuned
from one checkpoint at different input shapes have weights of one shape and can be averaged; the
soup is written with the input shape given. Which networks and shape: the command line.

    python docs/results/perception_v2/input_240x128/shape_soup.py --shape 256x112 --out runs/mix.pt A.pt B.pt ...
"""
from __future__ import annotations

import argparse
from dataclasses import replace

from croprow_perception.model_io import load_checkpoint, save_checkpoint
from croprow_perception.train import soup


def _shape(text: str) -> tuple[int, int]:
    """WIDTHxHEIGHT → (width, height), positive multiples of 16 (the U-Net's four poolings)."""
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not WIDTHxHEIGHT, e.g. 256x112") from None
    if w <= 0 or h <= 0 or w % 16 or h % 16:
        raise argparse.ArgumentTypeError(f"{text!r}: both sides must be positive multiples of 16")
    return w, h


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("models", nargs="+")
    ap.add_argument("--shape", required=True, type=_shape, help="WIDTHxHEIGHT of the soup's input")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    w, h = a.shape
    nets = [load_checkpoint(p)[0] for p in a.models]
    for n in nets:  # one input shape for all, so that train.soup's same-architecture check holds
        n.config = replace(n.config, input_size=w, input_height=h)
    save_checkpoint(a.out, soup(nets), {"soup_of": a.models, "shape": f"{w}x{h}"})
    print(f"the mean of {len(nets)} models at {w}x{h} written to {a.out}")


if __name__ == "__main__":
    main()
