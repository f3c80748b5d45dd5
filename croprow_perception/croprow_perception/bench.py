"""``croprow bench perception``: per-frame cost of the perception pipeline, stage by stage."""
from __future__ import annotations

import time

import cv2
import numpy as np
import torch

from croprow_msgs_py.codec import decode_compressed

from .detector import CropRowDetector
from .synthetic import field_image
from .tsm import triangle_scan

JPEG_QUALITY = 80  # as the stand-in driver (and realsense2_camera's compressed default) sends


def _times(fn, frames: int) -> np.ndarray:
    for _ in range(5):
        fn()
    out = np.empty(frames)
    for i in range(frames):
        t0 = time.perf_counter()
        fn()
        out[i] = (time.perf_counter() - t0) * 1000
    return out


def bench_perception(model: str | None = None, frames: int = 60) -> dict:
    """Median/p90 ms for the node's path from a 1280x720 JPEG to the line (decode at the reduced scale,
    U-Net, Triangle Scan, ground curve, row end, spacing), and each stage alone, with 1 and 2 threads."""
    frame = field_image()
    jpeg = cv2.imencode(".jpg", cv2.cvtColor(frame, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])[1]
    data = jpeg.tobytes()
    detector = CropRowDetector(model)
    rgb, size = decode_compressed(data, "jpeg", detector.size)
    prob = detector.segment(rgb)

    def end_to_end():
        img, sz = decode_compressed(data, "jpeg", detector.size)
        detector.detect(img, size=sz)

    stages = {"end_to_end": end_to_end,
              "decode": lambda: decode_compressed(data, "jpeg", detector.size),
              "unet": lambda: detector.segment(rgb),
              "after_unet": lambda: detector.locate(prob, size),
              "tsm": lambda: triangle_scan(prob, detector.tsm)}
    result: dict = {"frame": f"1280x720 JPEG q{JPEG_QUALITY}", "decoded": f"{rgb.shape[1]}x{rgb.shape[0]}",
                    "input_size": detector.size}
    rows = []
    for threads in (1, 2):
        torch.set_num_threads(threads)
        cv2.setNumThreads(threads)
        suffix = "" if threads == 2 else "_1thread"
        med = {}
        for name, fn in stages.items():
            t = _times(fn, frames if name in ("end_to_end", "unet") else frames * 3)
            med[name] = float(np.median(t))
            result[f"{name}_ms_median{suffix}"] = med[name]
            result[f"{name}_ms_p90{suffix}"] = float(np.percentile(t, 90))
        rows.append((threads, med, result[f"end_to_end_ms_p90{suffix}"]))
    table = ("| threads | end-to-end median (ms) | p90 | decode | U-Net | after the U-Net | of which TSM |\n"
             "|---|---|---|---|---|---|---|\n")
    for threads, med, p90 in rows:
        table += (f"| {threads} | {med['end_to_end']:.2f} | {p90:.2f} | {med['decode']:.2f} | {med['unet']:.2f} | "
                  f"{med['after_unet']:.2f} | {med['tsm']:.3f} |\n")
    result["table"] = table
    return result
