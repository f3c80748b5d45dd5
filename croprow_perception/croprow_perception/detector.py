"""Image → central crop row: resize, U-Net, Triangle Scan; no ROS."""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from croprow_msgs_py.errors import DataError
from croprow_msgs_py.line import CropRowLine

from .model_io import load_checkpoint, to_input
from .tsm import RowLine, TSMParams, triangle_scan
from .unet import fuse_batchnorm

MIN_SIDE = 16


class BadImageError(DataError):
    """The image cannot be processed (wrong shape, type or size)."""


def check_image(rgb: np.ndarray) -> None:
    """Raise BadImageError unless ``rgb`` is an HxWx3 uint8 array of a usable size."""
    if not isinstance(rgb, np.ndarray):
        raise BadImageError(f"expected a numpy array, got {type(rgb).__name__}")
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise BadImageError(f"expected an HxWx3 RGB image, got shape {rgb.shape}")
    if rgb.dtype != np.uint8:
        raise BadImageError(f"expected uint8 pixels, got {rgb.dtype}")
    if min(rgb.shape[:2]) < MIN_SIDE:
        raise BadImageError(f"image {rgb.shape[1]}x{rgb.shape[0]} is too small (min side {MIN_SIDE} px)")


@dataclass
class Detection:
    line: RowLine | None  # in pixels of the image as given; None when no row was found
    prob: np.ndarray  # row probability at the network resolution
    latency_ms: float
    width: int  # size of the image as given
    height: int

    def to_line(self, stamp_sec: int = 0, stamp_nanosec: int = 0, frame_id: str = "") -> CropRowLine:
        """The one conversion from a detection to the graph's line model (message, records)."""
        ln = self.line
        if ln is None:
            return CropRowLine(stamp_sec, stamp_nanosec, frame_id, self.width, self.height, False,
                               latency_ms=self.latency_ms)
        return CropRowLine(stamp_sec, stamp_nanosec, frame_id, self.width, self.height, True, ln.lx1, ln.lx2,
                           ln.confidence, ln.anchor_fallback, self.latency_ms)


class CropRowDetector:
    """Loads the U-Net once and detects the central row in RGB frames."""

    def __init__(self, model_path: str | Path | None = None, device: str = "cpu",
                 tsm: TSMParams = TSMParams(), threads: int | None = None) -> None:
        if threads:
            torch.set_num_threads(threads)
        model, self.info = load_checkpoint(model_path, device)
        # folded BatchNorm + channels-last memory: ≈1.6x faster on these CPUs than the plain model
        self.model = fuse_batchnorm(model).to(memory_format=torch.channels_last)
        self.device = torch.device(device)
        self.size = model.config.input_size
        self.tsm = tsm
        for _ in range(2):  # first inference allocates and tunes kernels: do it before frames arrive
            self.segment(np.zeros((self.size, self.size, 3), np.uint8))

    @torch.inference_mode()
    def segment(self, rgb: np.ndarray) -> np.ndarray:
        """Row probability (size × size float32) for one RGB frame of any size."""
        check_image(rgb)
        small = cv2.resize(rgb, (self.size, self.size), interpolation=cv2.INTER_AREA)
        logits = self.model(to_input(small).to(self.device).contiguous(memory_format=torch.channels_last))
        return torch.sigmoid(logits)[0, 0].float().cpu().numpy()

    def detect(self, rgb: np.ndarray) -> Detection:
        """Segment, run TSM and return the line in the input image's pixels."""
        t0 = time.perf_counter()
        prob = self.segment(rgb)
        line = triangle_scan(prob, self.tsm)
        if line is not None:
            line = line.scaled(rgb.shape[1], rgb.shape[0])
        return Detection(line, prob, (time.perf_counter() - t0) * 1000, rgb.shape[1], rgb.shape[0])
