"""numpy ⇄ sensor_msgs Image / CompressedImage with validation (our cv_bridge)."""
from __future__ import annotations

import sys

import cv2
import numpy as np
from sensor_msgs.msg import CompressedImage, Image

from .errors import ImageConversionError

# encoding → (dtype, channels)
ENCODINGS = {
    "rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3), "rgba8": (np.uint8, 4), "bgra8": (np.uint8, 4),
    "mono8": (np.uint8, 1), "8UC1": (np.uint8, 1), "8UC3": (np.uint8, 3),
    "mono16": (np.uint16, 1), "16UC1": (np.uint16, 1), "32FC1": (np.float32, 1),
}


__all__ = ["ImageConversionError", "image_to_numpy", "image_to_rgb", "numpy_to_image", "compressed_to_rgb",
           "compressed_to_rgb_scaled", "compressed_size",
           "rgb_to_compressed"]


def image_to_numpy(msg: Image) -> np.ndarray:
    """Image → array (H, W) or (H, W, C) in the message's own encoding, honouring step and endianness."""
    if msg.encoding not in ENCODINGS:
        raise ImageConversionError(f"unsupported image encoding {msg.encoding!r} (supported: {', '.join(ENCODINGS)})")
    dtype, channels = ENCODINGS[msg.encoding]
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if h == 0 or w == 0:
        raise ImageConversionError(f"empty image ({w}x{h})")
    row_bytes = w * channels * dt.itemsize
    if step < row_bytes:
        raise ImageConversionError(f"step {step} is smaller than width×channels×bytes = {row_bytes}")
    data = msg.data
    n = len(data)
    if n != h * step:
        raise ImageConversionError(f"data length {n} does not match height×step = {h}×{step} = {h * step}")
    try:
        buf = np.frombuffer(data, dtype=np.uint8)
    except TypeError:  # a plain list of ints
        buf = np.asarray(data, dtype=np.uint8)
    rows = buf.reshape(h, step)[:, :row_bytes]
    arr = np.ascontiguousarray(rows).view(dt).reshape(h, w, channels) if channels > 1 else \
        np.ascontiguousarray(rows).view(dt).reshape(h, w)
    if not arr.dtype.isnative:
        arr = arr.astype(arr.dtype.newbyteorder("="))
    return arr


def image_to_rgb(msg: Image) -> np.ndarray:
    """Image → HxWx3 uint8 RGB (colour encodings converted, mono replicated)."""
    arr = image_to_numpy(msg)
    enc = msg.encoding
    if enc in ("rgb8", "8UC3"):
        return arr
    if enc == "bgr8":
        return cv2.cvtColor(arr, cv2.COLOR_BGR2RGB)
    if enc == "rgba8":
        return np.ascontiguousarray(arr[..., :3])
    if enc == "bgra8":
        return cv2.cvtColor(arr, cv2.COLOR_BGRA2RGB)
    if enc in ("mono8", "8UC1"):
        return cv2.cvtColor(arr, cv2.COLOR_GRAY2RGB)
    raise ImageConversionError(f"encoding {enc!r} is not a colour image")


def numpy_to_image(arr: np.ndarray, encoding: str = "rgb8", stamp=None, frame_id: str = "") -> Image:
    """Array → Image; the array's shape and dtype must fit the encoding."""
    if encoding not in ENCODINGS:
        raise ImageConversionError(f"unsupported image encoding {encoding!r}")
    dtype, channels = ENCODINGS[encoding]
    if arr.size == 0:
        raise ImageConversionError("empty array")
    shape_ok = (arr.ndim == 2 and channels == 1) or (arr.ndim == 3 and arr.shape[2] == channels)
    if not shape_ok or arr.dtype != dtype:
        raise ImageConversionError(f"array {arr.shape} {arr.dtype} does not fit encoding {encoding}")
    arr = np.ascontiguousarray(arr)
    msg = Image()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(arr.shape[0]), int(arr.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0 if sys.byteorder == "little" or arr.dtype.itemsize == 1 else 1
    msg.step = int(arr.shape[1] * channels * arr.dtype.itemsize)
    msg.data = arr.tobytes()
    return msg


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


def compressed_to_rgb(msg: CompressedImage) -> np.ndarray:
    """CompressedImage (jpeg/png, including image_transport's "rgb8; jpeg compressed bgr8") → RGB."""
    return compressed_to_rgb_scaled(msg, None)[0]


def compressed_to_rgb_scaled(msg: CompressedImage, min_side: int | None) -> tuple[np.ndarray, tuple[int, int]]:
    """(RGB, (width, height) of the camera frame) of a CompressedImage; with ``min_side`` a JPEG is
    decoded at the smallest 1/2, 1/4 or 1/8 scale whose sides are still ≥ ``min_side`` (a network that
    sees 256x256 gains nothing from the full 1280x720)."""
    fmt = (msg.format or "").lower()
    if fmt and not any(k in fmt for k in ("jpeg", "jpg", "png")):
        raise ImageConversionError(f"unsupported compressed format {msg.format!r} (jpeg or png)")
    if len(msg.data) == 0:
        raise ImageConversionError("empty compressed image")
    data = bytes(msg.data)
    header = compressed_size(data) if min_side and data[:2] == b"\xff\xd8" else None
    factor = max((k for k in _REDUCED if header and min(header) // k >= min_side), default=1)
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), _REDUCED[factor])
    if bgr is None:
        raise ImageConversionError(f"compressed image ({msg.format or 'no format'}) could not be decoded")
    h, w = bgr.shape[:2]
    size = (w * factor, h * factor)
    if header and (-(-header[0] // factor), -(-header[1] // factor)) == (w, h):
        size = header  # the exact size (odd sides round up when scaled); a header that lies is not used
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), size


def rgb_to_compressed(rgb: np.ndarray, fmt: str = "jpeg", quality: int = 90, stamp=None,
                      frame_id: str = "") -> CompressedImage:
    """RGB array → CompressedImage in image_transport's format naming."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8 or rgb.size == 0:
        raise ImageConversionError(f"expected an HxWx3 uint8 RGB array, got {rgb.shape} {rgb.dtype}")
    ext = {"jpeg": ".jpg", "png": ".png"}.get(fmt)
    if ext is None:
        raise ImageConversionError(f"unsupported compressed format {fmt!r}")
    params = [cv2.IMWRITE_JPEG_QUALITY, quality] if fmt == "jpeg" else []
    ok, buf = cv2.imencode(ext, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), params)
    if not ok:
        raise ImageConversionError("encoding failed")
    msg = CompressedImage()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.format = f"rgb8; {fmt} compressed bgr8"
    msg.data = buf.tobytes()
    return msg
