"""numpy ⇄ sensor_msgs Image / CompressedImage with validation (our cv_bridge)."""
from __future__ import annotations

import sys

import cv2
import numpy as np
from sensor_msgs.msg import CompressedImage, Image

from .codec import compressed_size, decode_compressed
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


def compressed_to_rgb(msg: CompressedImage) -> np.ndarray:
    """CompressedImage (jpeg/png, including image_transport's "rgb8; jpeg compressed bgr8") → RGB."""
    return compressed_to_rgb_scaled(msg, None)[0]


def compressed_to_rgb_scaled(msg: CompressedImage, min_size: tuple[int, int] | None,
                             ) -> tuple[np.ndarray, tuple[int, int]]:
    """(RGB, (width, height) of the camera frame) of a CompressedImage; with ``min_size`` (width, height)
    a JPEG is decoded at the smallest 1/2, 1/4 or 1/8 scale still that large (``codec.decode_compressed``)."""
    return decode_compressed(bytes(msg.data), msg.format or "", min_size)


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
