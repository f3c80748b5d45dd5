"""Ground truth from the generator: row label masks and the robot's errors to the followed row."""
from __future__ import annotations

import math

import cv2
import numpy as np

from .camera import CameraParams, project
from .field import Field


def row_label_mask(fld: Field, cam: CameraParams, pos: np.ndarray, r_wo: np.ndarray,
                   thickness_at_512: float = 6.0, samples: int = 120) -> np.ndarray:
    """uint8 {0,255} mask with every visible row drawn as a line, CRDLD style (6 px at 512 px width)."""
    mask = np.zeros((cam.height, cam.width), np.uint8)
    thick = max(1, int(round(thickness_at_512 * cam.width / 512)))
    x = np.linspace(-2.0, fld.params.row_length + fld.params.row_extension, samples)
    for i in range(len(fld.row_offsets)):
        pts = np.stack([x, fld.row_y(i, x), np.zeros_like(x)], axis=1)
        uv, z = project(cam, pos, r_wo, pts)
        keep = (z > 0.2) & (x >= 0)
        if keep.sum() < 2:
            continue
        poly = np.round(uv[keep] * 16).astype(np.int32)
        ok = np.all(np.abs(poly) < 2 ** 26, axis=1)
        if ok.sum() >= 2:
            cv2.polylines(mask, [poly[ok].reshape(-1, 1, 2)], False, 255, thick, cv2.LINE_8, shift=4)
    return mask


def tracking_errors(fld: Field, row: int, x: float, y: float, yaw: float) -> tuple[float, float]:
    """(heading error rad, lateral offset m) of the robot against row ``row`` at its position.

    Heading error > 0: the robot points left of the row; lateral > 0: the robot is left of the row.
    """
    heading = fld.row_heading(x)
    err = math.atan2(math.sin(yaw - heading), math.cos(yaw - heading))
    lateral = (y - float(fld.row_y(row, x))) * math.cos(heading)
    return err, lateral
