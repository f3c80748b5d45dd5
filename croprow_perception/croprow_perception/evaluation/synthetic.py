"""Synthetic row masks and field-like frames with known geometry (tests, benchmarks, demos)."""
from __future__ import annotations

import cv2
import numpy as np


def row_mask(width: int, height: int, lines: list[tuple[float, float]], thickness: float = 0.012,
             top: float = 0.0) -> np.ndarray:
    """Float mask with one straight row per (x at y=0, x at y=H-1) pair, drawn from y = top·H down."""
    mask = np.zeros((height, width), np.uint8)
    t = max(1, int(round(thickness * width)))
    for x_top, x_bottom in lines:
        y0 = int(top * height)
        x0 = x_top + (x_bottom - x_top) * y0 / (height - 1)
        # draw at 16x sub-pixel precision so the true centre line is exact
        cv2.line(mask, (int(round(x0 * 16)), y0 * 16), (int(round(x_bottom * 16)), (height - 1) * 16), 1, t,
                 lineType=cv2.LINE_8, shift=4)
    return mask.astype(np.float32)


def converging_rows(width: int, height: int, centre_bottom: float, spacing: float, count: int = 5,
                    vanish: tuple[float, float] = (0.5, -0.25)) -> list[tuple[float, float]]:
    """Rows meeting at a vanishing point above the image; returns (x_top, x_bottom) pixel pairs."""
    vx, vy = vanish[0] * (width - 1), vanish[1] * height
    out = []
    for k in range(-(count // 2), count // 2 + 1):
        xb = (centre_bottom + k * spacing) * (width - 1)
        xt = vx + (xb - vx) * (0 - vy) / (height - 1 - vy)
        out.append((xt, xb))
    return out


def field_image(width: int = 1280, height: int = 720, seed: int = 0, centre_bottom: float = 0.5) -> np.ndarray:
    """A field-like RGB frame: soil noise with green rows converging to a vanishing point."""
    rng = np.random.default_rng(seed)
    img = np.clip(rng.normal(110, 25, (height, width, 3)), 0, 255).astype(np.uint8)
    img[..., 2] = (img[..., 2] * 0.8).astype(np.uint8)
    for xt, xb in converging_rows(width, height, centre_bottom, 0.3, 7):
        cv2.line(img, (int(xt), 0), (int(xb), height - 1), (60, 170, 50), max(4, width // 50))
    return img
