"""``croprow bag detect``: run perception offline on every image of a bag; write a new bag + summary."""
from __future__ import annotations

import csv
import json
import sys
import time
from pathlib import Path

from croprow_msgs_py import names
from croprow_msgs_py.bags import (IMAGE_TYPES, BagError, BagWriter, open_reader, select_connections, storage_of,
                                  typestore)
from croprow_msgs_py.image_conv import ImageConversionError, compressed_to_rgb, image_to_rgb, numpy_to_image
from croprow_msgs_py.line_msg import CropRowLine

from .detector import BadImageError, CropRowDetector
from .overlay import draw_overlay


def _plot(path: Path, rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t0 = rows[0]["t"] if rows else 0
    found = [r for r in rows if r["found"]]
    fig, axes = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True)
    axes[0].plot([r["t"] - t0 for r in found], [r["theta_deg"] for r in found], ".-", ms=3)
    axes[0].set_ylabel("Δθ (deg)")
    axes[1].plot([r["t"] - t0 for r in found], [r["dlx2_px512"] for r in found], ".-", ms=3, color="tab:orange")
    axes[1].set_ylabel("ΔLx2 (px at 512 width)")
    axes[1].set_xlabel("time in bag (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.axhline(0, color="k", lw=0.5)
    missed = [r["t"] - t0 for r in rows if not r["found"]]
    if missed:
        axes[0].plot(missed, [0] * len(missed), "rx", label="no row")
        axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def bag_detect(bag: Path, out: Path, topic: str | None = None, overlays: bool = False,
               detector: CropRowDetector | None = None, storage: str | None = None, progress: bool = True,
               log=sys.stderr) -> dict:
    """Detect rows in every image message; copies the bag, adds the line (and overlay) topics."""
    from rclpy.serialization import serialize_message
    from tqdm import tqdm

    reader = open_reader(bag)
    try:
        images = [c for c in reader.connections if c.msgtype in IMAGE_TYPES]
        if topic:
            images = [c for c in select_connections(reader, [topic]) if c.msgtype in IMAGE_TYPES]
            if not images:
                raise BagError(f"topic {topic} is not an Image/CompressedImage topic")
        if not images:
            have = ", ".join(f"{c.topic} [{c.msgtype}]" for c in reader.connections) or "nothing"
            raise BagError(f"bag {bag} has no Image or CompressedImage topic; it has: {have}")
        if len({c.topic for c in images}) > 1:
            raise BagError(f"bag has several image topics ({', '.join(sorted({c.topic for c in images}))}); "
                           f"choose one with --topic")
        detector = detector or CropRowDetector()
        store = typestore()
        image_ids = {c.id for c in images}
        storage = storage or storage_of(bag)
        writer = BagWriter(out, storage)
        rows: list[dict] = []
        skipped_types: set[str] = set()
        n_images = sum(c.msgcount for c in images)
        bar = tqdm(total=n_images, desc="bag detect", unit="frame", disable=not progress, file=log)
        t_start = time.perf_counter()
        try:
            for conn, stamp, data in reader.messages():
                msgdef = getattr(conn, "msgdef", None)
                if conn.msgtype in store.fielddefs:
                    writer.write(conn.topic, conn.msgtype, stamp, data)
                elif msgdef is not None and getattr(msgdef, "data", None):
                    writer.write(conn.topic, conn.msgtype, stamp, data, msgdef=msgdef.data,
                                 rihs01=getattr(conn, "digest", None))
                elif conn.msgtype not in skipped_types:
                    skipped_types.add(conn.msgtype)
                    print(f"warning: {conn.topic}: unknown message type {conn.msgtype} without a definition; "
                          f"not copied", file=log)
                if conn.id not in image_ids:
                    continue
                bar.update(1)
                try:
                    msg = store.deserialize_cdr(data, conn.msgtype)
                    rgb = compressed_to_rgb(msg) if conn.msgtype.endswith("CompressedImage") else image_to_rgb(msg)
                    det = detector.detect(rgb)
                except (ImageConversionError, BadImageError, ValueError) as exc:
                    rows.append({"t": stamp / 1e9, "found": False, "error": str(exc)})
                    print(f"warning: frame at {stamp / 1e9:.3f}s skipped: {exc}", file=log)
                    continue
                line = det.line
                hdr = msg.header
                result = CropRowLine(hdr.stamp.sec, hdr.stamp.nanosec, hdr.frame_id or names.CAMERA_OPTICAL_FRAME,
                                     rgb.shape[1], rgb.shape[0], line is not None,
                                     *((line.lx1, line.lx2, line.confidence, line.anchor_fallback) if line else ()),
                                     latency_ms=det.latency_ms)
                writer.write(names.LINE, "geometry_msgs/msg/PolygonStamped", stamp, serialize_message(result.to_msg()))
                if overlays:
                    from builtin_interfaces.msg import Time

                    img = draw_overlay(rgb, det.prob, line, detector.tsm)
                    ov = numpy_to_image(img, "rgb8", Time(sec=hdr.stamp.sec, nanosec=hdr.stamp.nanosec), hdr.frame_id)
                    writer.write(names.OVERLAY, "sensor_msgs/msg/Image", stamp, serialize_message(ov))
                rows.append({"t": stamp / 1e9, "stamp": f"{hdr.stamp.sec}.{hdr.stamp.nanosec:09d}",
                             "found": line is not None,
                             "lx1": None if line is None else line.lx1, "lx2": None if line is None else line.lx2,
                             "theta_deg": None if line is None else line.theta_deg,
                             "dlx2_px512": None if line is None else (line.lx2 - (rgb.shape[1] - 1) / 2) * 512 / rgb.shape[1],
                             "confidence": 0.0 if line is None else line.confidence,
                             "anchor_fallback": bool(line and line.anchor_fallback), "latency_ms": det.latency_ms})
            elapsed = time.perf_counter() - t_start
            writer.close()
        except BaseException:
            writer.abort()
            raise
        finally:
            bar.close()
    finally:
        reader.close()
    frames = [r for r in rows if "error" not in r]
    fps = len(rows) / elapsed if elapsed > 0 else 0.0
    summary = {"bag": str(bag), "out": str(out), "image_topic": images[0].topic, "frames": len(rows),
               "rows_found": sum(r["found"] for r in rows), "bad_frames": len(rows) - len(frames),
               "frames_per_s": fps}
    base = out.with_suffix("")
    with open(f"{base}.jsonl", "w") as fh:
        for r in rows:
            fh.write(json.dumps(r) + "\n")
    with open(f"{base}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["t", "stamp", "found", "lx1", "lx2", "theta_deg", "dlx2_px512",
                                           "confidence", "anchor_fallback", "latency_ms", "error"])
        w.writeheader()
        w.writerows(rows)
    _plot(Path(f"{base}.png"), rows)
    return summary
