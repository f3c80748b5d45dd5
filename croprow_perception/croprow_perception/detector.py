"""Image → central crop row: resize, U-Net, Triangle Scan; no ROS."""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from .model_io import load_checkpoint, to_input
from .tsm import RowLine, TSMParams, triangle_scan
from .unet import fuse_batchnorm

MIN_SIDE = 16


class BadImageError(ValueError):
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

    def to_record(self) -> dict:
        """Flat JSON-ready fields used by ``croprow detect`` and the nodes."""
        ln = self.line
        return {
            "lx1": None if ln is None else round(ln.lx1, 3),
            "lx2": None if ln is None else round(ln.lx2, 3),
            "theta_deg": None if ln is None else round(ln.theta_deg, 4),
            "confidence": 0.0 if ln is None else round(ln.confidence, 4),
            "anchor_fallback": None if ln is None else ln.anchor_fallback,
            "latency_ms": round(self.latency_ms, 3),
        }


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
        self.rgbd = model.config.in_channels == 4
        self.tsm = tsm
        if not self.rgbd:  # first inference allocates and tunes kernels: do it before frames arrive
            for _ in range(2):
                self.segment(np.zeros((self.size, self.size, 3), np.uint8))

    @torch.inference_mode()
    def segment(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> np.ndarray:
        """Row probability (size × size float32) for one RGB frame of any size."""
        check_image(rgb)
        small = cv2.resize(rgb, (self.size, self.size), interpolation=cv2.INTER_AREA)
        d = None
        if self.rgbd:
            if depth is None:
                raise BadImageError("this model needs a depth image (RGB-D) as well")
            d = cv2.resize(depth if depth.ndim == 2 else depth[..., 0], (self.size, self.size))
        logits = self.model(to_input(small, d).to(self.device).contiguous(memory_format=torch.channels_last))
        return torch.sigmoid(logits)[0, 0].float().cpu().numpy()

    def detect(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> Detection:
        """Segment, run TSM and return the line in the input image's pixels."""
        t0 = time.perf_counter()
        prob = self.segment(rgb, depth)
        line = triangle_scan(prob, self.tsm)
        if line is not None:
            line = line.scaled(rgb.shape[1], rgb.shape[0])
        return Detection(line, prob, (time.perf_counter() - t0) * 1000)
