"""Is there a bias in the bottom point that a constant or a linear correction would remove? From a
``croprow eval`` folder's ``per_image.jsonl`` (session 24: the default on CRDLD test, ``lx2_bias.txt``).

    python docs/results/perception_v2/line_confidence/lx2_bias.py eval_out/per_image.jsonl
"""
from __future__ import annotations

import json
import sys

import numpy as np


def main() -> None:
    rows = [json.loads(line) for line in open(sys.argv[1])]
    rows = [r for r in rows if r["pred"] is not None]
    truth, pred = np.array([r["truth"] for r in rows]), np.array([r["pred"] for r in rows])
    d = pred[:, 1] - truth[:, 1]  # px of a 512 px frame (the test frames are 512 wide)
    print(f"{len(d)} frames: signed Lx2 error mean {d.mean():+.2f} px, median {np.median(d):+.2f}")
    for shift in (-1.0, -0.5, 0.0, 0.5, 1.0):
        print(f"  the prediction shifted by {shift:+.1f} px: mean |ΔLx2| {np.abs(d + shift).mean():.3f} px")
    for name, x in (("the truth", truth[:, 1]), ("the prediction", pred[:, 1])):
        a, b = np.linalg.lstsq(np.c_[np.ones(len(x)), x - 255.5], d, rcond=None)[0]
        print(f"  error against {name}'s Lx2: {a:+.2f} px {b:+.3f} × (Lx2 − 255.5)")


if __name__ == "__main__":
    main()
