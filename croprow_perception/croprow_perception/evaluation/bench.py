"""``croprow bench perception``: per-frame cost of the perception pipeline, stage by stage."""
from __future__ import annotations

import itertools
import os
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from croprow_msgs_py.codec import decode_compressed
from croprow_msgs_py.errors import DataError

from ..detector import CropRowDetector, DetectorConfig, NetworkParams
from ..rowline.tsm import triangle_scan
from .cpu import CpuMeter, describe
from .synthetic import field_image

JPEG_QUALITY = 80  # as the stand-in driver (and realsense2_camera's compressed default) sends


def bench_jpeg(rgb: np.ndarray | None = None) -> bytes:
    """The frame every perception benchmark times: the synthetic field (or ``rgb`` resized), 1280×720, JPEG q80."""
    rgb = field_image() if rgb is None else cv2.resize(rgb, (1280, 720), interpolation=cv2.INTER_AREA)
    bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    return cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])[1].tobytes()


def stream_jpegs(folder: Path) -> list[bytes]:
    """``--stream``: a folder's images (a CRDLD split's ``image/`` or any folder of pictures) as the camera
    would send them — 1280×720 JPEG q80 — to time the path over real frames, unsure ones among them."""
    from ..segmentation.dataset import read_rgb

    if not folder.is_dir():
        raise DataError(f"{folder}: no such folder of images to stream")
    image_dir = folder / "image" if (folder / "image").is_dir() else folder
    files = sorted(p for p in image_dir.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png"))
    if not files:
        raise DataError(f"{folder}: no .jpg or .png images to stream")
    return [bench_jpeg(read_rgb(p)) for p in files]


def _times(fns: list, frames: int) -> list[np.ndarray]:
    """ms per call of each function, called in turn frame by frame (the order alternating), so that
    a machine whose speed drifts slows them all alike and their ratio stays fair."""
    for _ in range(5):
        for fn in fns:
            fn()
    out = [np.empty(frames) for _ in fns]
    for i in range(frames):
        order = range(len(fns)) if i % 2 == 0 else reversed(range(len(fns)))
        for k in order:
            t0 = time.perf_counter()
            fns[k]()
            out[k][i] = (time.perf_counter() - t0) * 1000
    return out


def path_stages(model: str | None, data: bytes, flip_average: bool = False,
                stream: list[bytes] | None = None) -> tuple[dict, dict]:
    """The model's description, and the node's path for it and each of its stages alone, as callables;
    with ``stream``, also the path over those frames in turn (``stream``; ``about["stream_mirrored"]``: how
    many of them take the mirror pass)."""
    detector = CropRowDetector(DetectorConfig(model_path=model, network=NetworkParams(flip_average=flip_average)))
    rgb, size = decode_compressed(data, "jpeg", detector.size)
    about = detector.describe() | {"decoded": f"{rgb.shape[1]}x{rgb.shape[0]}"}
    about["model"] += " + flip average" if flip_average else ""
    x = detector.prepare(rgb)
    prob = detector.infer(x)

    def detect(jpeg: bytes, mirror: bool | None = None):
        """The node's path for one JPEG; ``mirror`` True: as for an unsure frame (the mirror pass too)."""
        img, sz = decode_compressed(jpeg, "jpeg", detector.size)
        return detector.find(detector.prepare(img), sz, mirror=mirror)

    stages = {}
    if stream:
        about["stream_mirrored"] = sum(detect(jpeg).mirrored for jpeg in stream)
        frames = itertools.cycle(stream)
        stages["stream"] = lambda: detect(next(frames))
    return about, stages | {"end_to_end": lambda: detect(data), "unsure_frame": lambda: detect(data, mirror=True),
                   "decode": lambda: decode_compressed(data, "jpeg", detector.size),
                   "prepare": lambda: detector.prepare(rgb),
                   "unet": lambda: detector.infer(x),
                   "after_unet": lambda: detector.locate(prob, size),
                   "tsm": lambda: triangle_scan(prob, detector.tsm),
                   "line_curve": lambda: detector.row_curve(prob, size)}


def bench_perception(models: list[str | None] | None = None, frames: int = 60, flip_average: bool = False,
                     stream: list[bytes] | None = None) -> dict:
    """Median/p90 ms for the node's path from a 1280x720 JPEG to the line (decode at the reduced scale,
    resize and normalise with the colour check (``colour.lift_colour``), U-Net, Triangle Scan, ground
    curve, row end, spacing), and each stage alone
    (with ``line_curve``: the Triangle Scan with its refinement and the ground curve, what steers),
    with 1 and 2 threads, for each of ``models`` (None: the shipped default), measured interleaved;
    ``ratio`` is each model's end-to-end time over the first's (median of per-frame ratios);
    ``unsure_frame`` the same path for a frame whose line is under ``network.flip_below`` — the bench's
    frame is not (line confidence 0.96), a fifth of CRDLD's test frames are
    (docs/results/perception_v2/flip_below/flip_when_unsure.txt) — the mirror pass too;
    ``stage_ms`` the slower of the node's two stages (decode + resize + normalise; U-Net + after);
    ``flip_average``: each model also with ``network.flip_average`` on, after them; ``stream``
    (``stream_jpegs``): also the path over those frames, each once per thread count — its median, p90 and
    mean, and the share of them that took the mirror pass."""
    models = list(models or [None])
    data = bench_jpeg()
    built = [path_stages(m, data, flip, stream) for flip in ((False, True) if flip_average else (False,))
             for m in models]
    results = [about for about, _ in built]
    meter = CpuMeter({"bench": os.getpid()})
    table = ("| model | threads | end-to-end median (ms) | p90 | ratio | an unsure frame | decode | resize + normalise "
             "| U-Net | after the U-Net | of which TSM | TSM + curve | node's slower stage |\n" + "|---" * 13 + "|\n")
    for threads in (1, 2):
        torch.set_num_threads(threads)
        cv2.setNumThreads(threads)
        suffix = "" if threads == 2 else "_1thread"
        for name in built[0][1]:
            calls = frames if name in ("end_to_end", "unsure_frame", "unet") else frames * 3  # short stages: more
            calls = len(stream) if name == "stream" else calls
            times = _times([stages[name] for _, stages in built], calls)
            for res, t in zip(results, times):
                res[f"{name}_ms_median{suffix}"] = float(np.median(t))
                res[f"{name}_ms_p90{suffix}"] = float(np.percentile(t, 90))
                res[f"{name}_ms_mean{suffix}"] = float(np.mean(t))
                if name == "end_to_end":
                    res[f"ratio{suffix}"] = float(np.median(t / times[0]))
        for res in results:
            # the node decodes the next frame (decode + resize + normalise) while the network and what
            # follows work on the last: with a core for each, the slower of the two sets the frame rate
            res[f"stage_ms{suffix}"] = max(res[f"decode_ms_median{suffix}"] + res[f"prepare_ms_median{suffix}"],
                                           res[f"unet_ms_median{suffix}"] + res[f"after_unet_ms_median{suffix}"])
            table += (f"| {res['model']} | {threads} | {res[f'end_to_end_ms_median{suffix}']:.2f} | "
                      f"{res[f'end_to_end_ms_p90{suffix}']:.2f} | {res[f'ratio{suffix}']:.2f} | "
                      f"{res[f'unsure_frame_ms_median{suffix}']:.2f} | "
                      f"{res[f'decode_ms_median{suffix}']:.2f} | {res[f'prepare_ms_median{suffix}']:.2f} | "
                      f"{res[f'unet_ms_median{suffix}']:.2f} | {res[f'after_unet_ms_median{suffix}']:.2f} | "
                      f"{res[f'tsm_ms_median{suffix}']:.3f} | {res[f'line_curve_ms_median{suffix}']:.3f} | "
                      f"{res[f'stage_ms{suffix}']:.2f} |\n")
    if stream:
        table += ("\n| model | threads | over the stream's frames: median (ms) | p90 | mean | frames with the mirror "
                  "pass |\n" + "|---" * 6 + "|\n")
        for res in results:
            res["stream_frames"] = len(stream)
            res["stream_mirrored_share"] = res["stream_mirrored"] / len(stream)
            for threads, suffix in ((1, "_1thread"), (2, "")):
                table += (f"| {res['model']} | {threads} | {res[f'stream_ms_median{suffix}']:.2f} | "
                          f"{res[f'stream_ms_p90{suffix}']:.2f} | {res[f'stream_ms_mean{suffix}']:.2f} | "
                          f"{100 * res['stream_mirrored_share']:.1f} % of {len(stream)} |\n")
    cpu = meter.read()  # a VM's hypervisor can take a third of the CPU: the figures above are of this machine now
    table += f"\n{describe(cpu)}\n"
    return {"frame": f"1280x720 JPEG q{JPEG_QUALITY}", "decoded": results[0]["decoded"],
            "frames": frames, "models": results, "cpu": cpu, "table": table}
