"""Image corruptions for ``croprow robustness``: what a field camera does to a frame (blur from a bumping
robot, a low-bandwidth link's JPEG, dusk, a white balance that drifts), as named, parametrised
functions of an RGB frame. Sizes are in pixels of a 512 px wide frame (as ΔLx2 is), so one spec means
the same on any camera; every corruption is deterministic (noise from a fixed seed)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import cv2
import numpy as np

from croprow_msgs_py.errors import ConfigError

from .metrics import REFERENCE_WIDTH  # sizes are given in its pixels, as ΔLx2 is


@dataclass(frozen=True)
class Corruption:
    """One named corruption with its parameters, e.g. ``motion-blur:17`` or ``white-balance:1.15/1/0.85``."""

    kind: str
    params: tuple[float, ...]

    @property
    def spec(self) -> str:
        return f"{self.kind}:{'/'.join(f'{p:g}' for p in self.params)}"

    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(KINDS[self.kind][0](rgb, *self.params))


def _px(rgb: np.ndarray, px_at_512: float) -> float:
    return px_at_512 * rgb.shape[1] / REFERENCE_WIDTH


def motion_blur(rgb: np.ndarray, length: float) -> np.ndarray:
    """Sideways motion blur over ``length`` px (the camera swaying as the robot rolls over a bump)."""
    k = max(1, int(round(_px(rgb, length))))
    kernel = np.full((1, k), 1.0 / k, np.float32)
    return cv2.filter2D(rgb, -1, kernel, borderType=cv2.BORDER_REFLECT)


def defocus(rgb: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur of standard deviation ``sigma`` px (a lens out of focus or dirty)."""
    return cv2.GaussianBlur(rgb, (0, 0), max(1e-3, _px(rgb, sigma)))


def jpeg(rgb: np.ndarray, quality: float) -> np.ndarray:
    """Re-compressed as JPEG at ``quality`` 1–100 (a recording or link that saves bandwidth)."""
    data = cv2.imencode(".jpg", rgb, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])[1]
    return cv2.imdecode(data, cv2.IMREAD_UNCHANGED)


def noise(rgb: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian sensor noise of ``sigma`` grey levels (a dim scene at high gain), from a fixed seed."""
    rng = np.random.default_rng(0)
    return np.clip(rgb + rng.normal(0.0, sigma, rgb.shape), 0, 255).astype(np.uint8)


def exposure(rgb: np.ndarray, gain: float) -> np.ndarray:
    """Every channel times ``gain``, clipped (under- or over-exposure)."""
    return np.clip(rgb * float(gain), 0, 255).astype(np.uint8)


def fog(rgb: np.ndarray, amount: float) -> np.ndarray:
    """Blended towards a flat light grey by ``amount`` (haze, dust, a misted lens)."""
    return np.clip(rgb * (1 - amount) + 200.0 * amount, 0, 255).astype(np.uint8)


def saturation(rgb: np.ndarray, factor: float) -> np.ndarray:
    """Colour scaled about each pixel's grey by ``factor``: 0 is a grey frame (a monochrome camera or
    dusk), 1 the frame itself."""
    grey = rgb.mean(axis=2, keepdims=True)
    return np.clip(grey + (rgb - grey) * factor, 0, 255).astype(np.uint8)


def white_balance(rgb: np.ndarray, red: float, green: float, blue: float) -> np.ndarray:
    """Each channel times its gain (a white balance set for other light: 1.15/1/0.85 is warm)."""
    return np.clip(rgb * np.array([red, green, blue])[None, None], 0, 255).astype(np.uint8)


def resolution(rgb: np.ndarray, factor: float) -> np.ndarray:
    """Shrunk by ``factor`` and enlarged back (a cheaper camera, or a frame sent small)."""
    h, w = rgb.shape[:2]
    small = cv2.resize(rgb, (max(1, int(w / factor)), max(1, int(h / factor))), interpolation=cv2.INTER_AREA)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)


KINDS: dict[str, tuple[Callable, int]] = {  # name: (function, number of parameters)
    "motion-blur": (motion_blur, 1), "defocus": (defocus, 1), "jpeg": (jpeg, 1), "noise": (noise, 1),
    "exposure": (exposure, 1), "fog": (fog, 1), "saturation": (saturation, 1),
    "white-balance": (white_balance, 3), "resolution": (resolution, 1),
}

# the conditions `croprow robustness` runs when none is named: each at a level a field camera reaches
DEFAULT_SPECS = ("motion-blur:9", "motion-blur:17", "defocus:3", "jpeg:30", "jpeg:15", "noise:20", "exposure:0.5",
                 "exposure:1.8", "fog:0.5", "saturation:0.6", "saturation:0.2", "saturation:0",
                 "white-balance:1.15/1/0.85", "white-balance:1.4/1/0.6", "white-balance:0.8/0.95/1.3",
                 "resolution:4")


def parse(spec: str) -> Corruption:
    """``kind:p`` or ``kind:p1/p2/p3`` → a Corruption; a ConfigError names what is wrong."""
    kind, _, rest = spec.partition(":")
    if kind not in KINDS:
        raise ConfigError(f"unknown corruption {kind!r} in {spec!r} (one of: {', '.join(KINDS)})")
    try:
        params = tuple(float(p) for p in rest.split("/"))
    except ValueError:
        raise ConfigError(f"corruption {spec!r}: its parameters must be numbers, e.g. {kind}:"
                          f"{'/'.join(['1'] * KINDS[kind][1])}") from None
    if len(params) != KINDS[kind][1] or not all(np.isfinite(params)) or min(params) < 0:
        raise ConfigError(f"corruption {spec!r}: {kind} takes {KINDS[kind][1]} number(s) >= 0")
    if kind == "resolution" and params[0] < 1:
        raise ConfigError(f"corruption {spec!r}: the resolution factor must be >= 1")
    if kind == "jpeg" and not 1 <= params[0] <= 100:
        raise ConfigError(f"corruption {spec!r}: the JPEG quality must be 1..100")
    return Corruption(kind, params)
