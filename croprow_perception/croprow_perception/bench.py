"""``croprow bench perception``: per-frame cost of the perception pipeline."""
from __future__ import annotations

import time

import cv2
import numpy as np
import torch

from .detector import CropRowDetector
from .synthetic import field_image
from .tsm import triangle_scan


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
    """Median/p90 ms for decode+resize+U-Net+TSM (1280x720 JPEG) and TSM alone, 1 and 2 threads."""
    frame = field_image()
    jpeg = cv2.imencode(".jpg", cv2.cvtColor(frame, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 90])[1]
    detector = CropRowDetector(model)
    prob = detector.segment(frame)

    def end_to_end():
        rgb = cv2.cvtColor(cv2.imdecode(jpeg, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        detector.detect(rgb)

    result: dict = {"frame": "1280x720 JPEG", "input_size": detector.size}
    rows = []
    for threads in (1, 2):
        torch.set_num_threads(threads)
        cv2.setNumThreads(threads)
        e2e = _times(end_to_end, frames)
        tsm = _times(lambda: triangle_scan(prob, detector.tsm), frames * 3)
        suffix = "" if threads == 2 else "_1thread"
        result[f"end_to_end_ms_median{suffix}"] = float(np.median(e2e))
        result[f"end_to_end_ms_p90{suffix}"] = float(np.percentile(e2e, 90))
        result[f"tsm_ms_median{suffix}"] = float(np.median(tsm))
        result[f"tsm_ms_p90{suffix}"] = float(np.percentile(tsm, 90))
        rows.append((threads, e2e, tsm))
    table = "| threads | end-to-end median (ms) | end-to-end p90 | TSM median (ms) | TSM p90 |\n|---|---|---|---|---|\n"
    for threads, e2e, tsm in rows:
        table += (f"| {threads} | {np.median(e2e):.2f} | {np.percentile(e2e, 90):.2f} | "
                  f"{np.median(tsm):.3f} | {np.percentile(tsm, 90):.3f} |\n")
    result["table"] = table
    return result
