"""Image categories for per-category error tables.

CRDLD's paper categories (a–k) come from a CSV when the data set provides one; otherwise
measurable image properties give descriptive categories (marked ``auto:``).
"""
from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np

from ..rowline.tsm import RowLine

PAPER_CATEGORIES = {
    "a": "horizontal shadow", "b": "front shadow", "c": "small crops", "d": "large crops",
    "e": "sparse weed", "f": "dense weed", "g": "sunny", "h": "cloudy", "i": "discontinuities",
    "j": "slope/curve", "k": "tire tracks",
}


def read_category_csv(path: Path) -> dict[str, tuple[str, ...]]:
    """``name,category[,category…]`` rows (name = file stem); letters a–k expand to the paper's names."""
    table: dict[str, tuple[str, ...]] = {}
    with open(path, newline="") as fh:
        for row in csv.reader(fh):
            if not row or row[0].startswith("#") or row[0] == "name":
                continue
            cats = tuple(PAPER_CATEGORIES.get(c.strip(), c.strip()) for c in row[1:] if c.strip())
            table[Path(row[0].strip()).stem] = cats
    return table


def auto_categories(rgb: np.ndarray, truth: RowLine) -> tuple[str, ...]:
    """Descriptive tags from the image and the true line: crop cover, strong shadow, pose."""
    img = rgb.astype(np.int16)
    exg = 2 * img[..., 1] - img[..., 0] - img[..., 2]
    green = float((exg > 25).mean())
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    value = hsv[..., 2].astype(np.float32)
    dark = float((value < 0.45 * np.median(value)).mean())
    tags = ["auto: small crops" if green < 0.15 else ("auto: large crops" if green > 0.35 else "auto: medium crops")]
    if dark > 0.05:
        tags.append("auto: strong shadows")
    if abs(truth.theta_deg) > 5:
        tags.append("auto: heading > 5°")
    if abs(truth.lx2 - (truth.width - 1) / 2) > 0.12 * truth.width:
        tags.append("auto: offset > 12 % width")
    return tuple(tags)
