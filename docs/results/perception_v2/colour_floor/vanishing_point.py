"""Could the other rows' vanishing point steady the central row's line? On the labels alone: each labelled
row's line fitted (as ``groundtruth`` fits the central one), the vanishing point of the rows other than the
central one by least squares, and the central line drawn through it and the labelled central line's own
bottom point — its angle against the labelled central line's.

    python docs/results/perception_v2/colour_floor/vanishing_point.py --data ../shared/data/crdld_v1

Session 23 (``vanishing_point.txt``): test 0.39° mean (median 0.32°, 247 frames with three rows or more),
the upright train frames 0.95° (median 0.38°); the point lies just above the image (median 22 px above the
top edge of a 256 px label), where the network's line is pinned already by the far rows — so it could
only steady the angle about a point the line has, not the bottom end that ΔLx2 reads. Not pursued.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import cv2
import numpy as np

from croprow_perception.dataset import list_pairs, read_label
from croprow_perception.groundtruth import _fit_x_of_y, central_row_from_label


def row_lines(label: np.ndarray, top_cut: float = 0.3) -> list[tuple[float, float]]:
    """x = a·y + b of each labelled row long enough to fit (told apart below ``top_cut``·H)."""
    h, w = label.shape
    low = label.copy()
    low[: int(top_cut * h)] = 0
    n, cc, stats, _ = cv2.connectedComponentsWithStats(low, connectivity=8)
    lines = []
    for i in range(1, n):
        if stats[i, cv2.CC_STAT_AREA] < 20 or stats[i, cv2.CC_STAT_HEIGHT] < 0.2 * h:
            continue
        ys, xs = np.nonzero(cc == i)
        lines.append(_fit_x_of_y(ys.astype(float), xs.astype(float), max(2.0, 0.012 * w)))
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="CRDLD folder with train/ and test/")
    args = ap.parse_args()
    for split in ("test", "train"):
        errors, heights = [], []
        for _, lab_p in list_pairs(args.data / split):
            label = read_label(lab_p)
            h = label.shape[0]
            truth = central_row_from_label(label)
            if truth is None or (split == "train" and abs(truth.theta_deg) > 20):
                continue
            lines = row_lines(label)
            if len(lines) < 3:
                continue
            central = int(np.argmin([abs(a * (h - 1) + b - truth.lx2) for a, b in lines]))
            others = [ln for k, ln in enumerate(lines) if k != central]
            (y0, x0), *_ = np.linalg.lstsq(np.array([[a, -1.0] for a, _ in others]),
                                           np.array([-b for _, b in others]), rcond=None)
            through = math.degrees(math.atan((truth.lx2 - x0) / (h - 1 - y0)))
            errors.append(abs(through - truth.theta_deg))
            heights.append(y0)
        e = np.array(errors)
        print(f"{split}: {e.size} frames, the central line through the others' vanishing point "
              f"{e.mean():.2f}° (median {np.median(e):.2f}°, p90 {np.percentile(e, 90):.2f}°); the point at "
              f"y = {np.median(heights):.0f} px (median; the label {h} px high)")


if __name__ == "__main__":
    main()
