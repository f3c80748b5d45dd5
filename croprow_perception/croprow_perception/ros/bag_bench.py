"""``croprow bench bag-detect``: frames/s of ``croprow bag detect`` on a bag, one frame at a time against batches."""
from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from croprow_msgs_py import names
from croprow_msgs_py.errors import ConfigError

from ..detector import CropRowDetector
from ..evaluation.bench import stream_jpegs
from ..evaluation.cpu import CpuMeter, describe, process_cpu_seconds
from ..segmentation.thread_choice import ThreadChooser
from .bag_detect import OfflineParams, bag_detect

STREAM_RATE_HZ = 15.0  # the made bag's frames are stamped this far apart


@dataclass(frozen=True)
class Way:
    """One way of running ``bag detect``: how frames reach the network, and the network's torch threads."""

    name: str
    offline: OfflineParams
    threads: int
    adaptive: bool = True  # the CLI's default: one thread instead of ``threads`` while one is faster


# ``bag detect`` as it ran before batches: each frame decoded at full size, then prepared, through the network
# and written, one after another on one thread, the network on torch's threads (2 here), adaptive
ONE_AT_A_TIME = Way("one frame at a time",
                    OfflineParams(batch=1, decode_threads=0, network_workers=0, reduced_decode=False), 2)


def default_way() -> Way:
    """``croprow bag detect``'s defaults (OfflineParams, ``--threads`` from bag_detect.NETWORK_THREADS)."""
    from .bag_detect import NETWORK_THREADS

    return Way("defaults", OfflineParams(), NETWORK_THREADS)


def sweep_ways(batches=(1, 4, 16, 32), decode_threads=(1, 2), splits=((1, 2), (1, 1), (2, 1))) -> list[Way]:
    """The batch sizes × decoding threads × (network workers, torch threads each) ``--sweep`` measures, the
    thread counts fixed."""
    return [Way(f"batch {b}, {d} decoding, {w}x{t} network", OfflineParams(batch=b, decode_threads=d,
                                                                          network_workers=w), t, adaptive=False)
            for b in batches for d in decode_threads for w, t in splits]


def make_stream_bag(out: Path, folder: Path, frames: int = 430) -> Path:
    """A bag of ``frames`` camera frames made from a folder of images (a CRDLD split's, cycled), each sent as
    ``bench perception --stream`` sends them — 1280×720 JPEG q80 — on the camera's compressed topic."""
    from builtin_interfaces.msg import Time
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import CompressedImage

    from croprow_msgs_py.bags import BagWriter

    jpegs = stream_jpegs(folder)
    writer = BagWriter(out, "mcap")
    try:
        t0 = 1_700_000_000 * 10**9
        for i in range(frames):
            t = t0 + int(i * 1e9 / STREAM_RATE_HZ)
            msg = CompressedImage(format="rgb8; jpeg compressed bgr8", data=jpegs[i % len(jpegs)])
            msg.header.stamp = Time(sec=t // 10**9, nanosec=t % 10**9)
            msg.header.frame_id = names.CAMERA_OPTICAL_FRAME
            writer.write(names.CAMERA_COMPRESSED, "sensor_msgs/msg/CompressedImage", t, serialize_message(msg))
    except BaseException:
        writer.abort()
        raise
    writer.close()
    return out


def bench_bag_detect(bag: Path, ways: list[Way] | None = None, runs: int = 5, log=None) -> dict:
    """frames/s of ``bag_detect`` over ``bag`` for each way (default: one frame at a time, and the defaults),
    ``runs`` times each, the ways in turn and their order alternating run by run so that a machine whose load
    drifts slows them alike: each way's median and spread, and its median ratio to the first way run by run."""
    if runs < 1:
        raise ConfigError("--runs must be at least 1")
    ways = ways or [ONE_AT_A_TIME, default_way()]
    detector = CropRowDetector()
    meter = CpuMeter({"bench": os.getpid()})
    fps = np.zeros((runs, len(ways)))
    cpu_ms = np.zeros((runs, len(ways)))
    frames = None
    devnull = open(os.devnull, "w")
    work = Path(tempfile.mkdtemp(prefix="croprow_bench_bag_"))
    try:
        for r in range(runs):
            order = range(len(ways)) if r % 2 == 0 else reversed(range(len(ways)))
            for k in order:
                way = ways[k]
                torch.set_num_threads(way.threads)
                detector.thread_chooser = ThreadChooser(way.threads) if way.adaptive else None
                out = work / f"run{r}_{k}"
                c0 = process_cpu_seconds(os.getpid())
                s = bag_detect(bag, out, detector=detector, progress=False, log=log or devnull, offline=way.offline)
                # the CPU the run took (summaries and plot included): on a shared machine, what the work costs
                cpu_ms[r, k] = (process_cpu_seconds(os.getpid()) - c0) * 1000 / max(s["frames"], 1)
                fps[r, k], frames = s["frames_per_s"], s["frames"]
                for p in work.iterdir():
                    shutil.rmtree(p) if p.is_dir() else p.unlink()
                if log is not None:
                    print(f"run {r + 1}/{runs}: {way.name}: {fps[r, k]:.1f} frames/s, "
                          f"{cpu_ms[r, k]:.1f} CPU ms a frame",
                          file=log)
    finally:
        devnull.close()
        shutil.rmtree(work, ignore_errors=True)
    cpu = meter.read()
    results = []
    table = ("| way | batch | decoding threads | decode | network workers × torch threads | frames/s median | "
             "min … max | ratio to the first (median of runs) | CPU ms a frame (all threads) |\n" + "|---" * 9 + "|\n")
    for k, way in enumerate(ways):
        o = way.offline
        res = {"way": way.name, **{f.name: getattr(o, f.name) for f in o.__dataclass_fields__.values()},
               "threads": way.threads, "adaptive_threads": way.adaptive, "frames_per_s": fps[:, k].tolist(),
               "frames_per_s_median": float(np.median(fps[:, k])),
               "ratio_median": float(np.median(fps[:, k] / fps[:, 0])),
               "cpu_ms_per_frame_median": float(np.median(cpu_ms[:, k]))}
        results.append(res)
        table += (f"| {way.name} | {o.batch} | {o.decode_threads} | {'reduced' if o.reduced_decode else 'full'} | "
                  f"{o.network_workers} × {way.threads}{' adaptive' if way.adaptive else ''} | "
                  f"{res['frames_per_s_median']:.1f} | {fps[:, k].min():.1f} … {fps[:, k].max():.1f} | "
                  f"{res['ratio_median']:.2f} | {res['cpu_ms_per_frame_median']:.1f} |\n")
    table += (f"\n{frames} frames of {bag}, {runs} runs of each way, in turn (order alternating); "
              f"the machine may be shared: compare the ratios\n{describe(cpu)}\n")
    return {"bag": str(bag), "frames": frames, "runs": runs, "ways": results, "cpu": cpu, "table": table}


def parse_sweep(text: str) -> list[Way]:
    """``--sweep BATCHES/DECODING/WORKERSxTHREADS``, e.g. ``4,16/1,2/1x2,2x1`` (empty: sweep_ways' own)."""
    if not text:
        return sweep_ways()
    try:
        batches, decoding, splits = text.split("/")
        batches, decoding = [tuple(int(v) for v in p.split(",")) for p in (batches, decoding)]
        splits = [tuple(int(v) for v in p.split("x")) for p in splits.split(",")]
        ok = min(batches) >= 1 and min(decoding) >= 0 and all(len(p) == 2 and p[0] >= 0 and p[1] >= 1
                                                             for p in splits)
    except ValueError:
        ok = False
    if not ok:
        raise ConfigError(f"--sweep wants BATCHES/DECODING_THREADS/WORKERSxTHREADS such as 4,16/1,2/1x2,2x1 "
                          f"(batches and torch threads >= 1, decoding threads and workers >= 0), not {text!r}")
    return sweep_ways(batches, decoding, splits)
