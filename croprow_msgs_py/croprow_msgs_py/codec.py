"""Compressed camera frames (JPEG, PNG) → RGB, at a reduced scale when that is all a network needs
(no ROS: ``image_conv`` wraps it for CompressedImage messages, the benchmarks use it on bytes)."""
from __future__ import annotations

import cv2
import numpy as np

from .errors import ImageConversionError


def compressed_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a JPEG's frame header or a PNG's IHDR, without decoding; None if not found."""
    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 24:
        return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    if data[:2] != b"\xff\xd8":
        return None
    i = 2
    while i + 9 <= len(data):
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:  # markers without a length
            i += 2
            continue
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):  # SOFn: P, Y, X
            return int.from_bytes(data[i + 7:i + 9], "big"), int.from_bytes(data[i + 5:i + 7], "big")
        i += 2 + int.from_bytes(data[i + 2:i + 4], "big")
    return None


# cv2.imdecode's DCT-domain downscaling: a 1280x720 JPEG decodes ≈ 1.4x faster at 1/2, 2.4x at 1/4
_REDUCED = {1: cv2.IMREAD_COLOR, 2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4,
            8: cv2.IMREAD_REDUCED_COLOR_8}


def decode_compressed(data: bytes, fmt: str = "", min_size: tuple[int, int] | None = None,
                      ) -> tuple[np.ndarray, tuple[int, int]]:
    """(RGB, (width, height) of the full frame) of JPEG/PNG bytes (``fmt``: image_transport's format
    string, empty = guess); with ``min_size`` (width, height) a JPEG is decoded at the smallest 1/2, 1/4
    or 1/8 scale that is still at least that wide and high (a network that sees 256x256 gains nothing
    from 1280x720)."""
    if fmt and not any(k in fmt.lower() for k in ("jpeg", "jpg", "png")):
        raise ImageConversionError(f"unsupported compressed format {fmt!r} (jpeg or png)")
    if len(data) == 0:
        raise ImageConversionError("empty compressed image")
    header = compressed_size(data) if min_size and data[:2] == b"\xff\xd8" else None
    factor = max((k for k in _REDUCED if header and header[0] // k >= min_size[0] and header[1] // k >= min_size[1]),
                 default=1)
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), _REDUCED[factor])
    if bgr is None:
        raise ImageConversionError(f"compressed image ({fmt or 'no format'}) could not be decoded")
    h, w = bgr.shape[:2]
    size = (w * factor, h * factor)
    if header and (-(-header[0] // factor), -(-header[1] // factor)) == (w, h):
        size = header  # the exact size (odd sides round up when scaled); a header that lies is not used
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), size
