"""``croprow bag detect``: run perception offline on every image of a bag; write a new bag + summary."""
from __future__ import annotations

import csv
import json
import sys
import time
from pathlib import Path

from croprow_msgs_py import names
from croprow_msgs_py.bags import (
    IMAGE_TYPES,
    BagError,
    BagWriter,
    decode,
    open_reader,
    select_connections,
    storage_of,
    typestore,
)
from croprow_msgs_py.errors import DataError
from croprow_msgs_py.image_conv import compressed_to_rgb, image_to_rgb, numpy_to_image
from croprow_msgs_py.line import RECORD_FIELDS

from .detector import CropRowDetector, frame_notes
from .overlay import draw_detection
from .tracking import RowTracker

# t: bag receive time (s); then CropRowLine.record(); track: the tracker's verdict (--track)
CSV_FIELDS = ("t",) + RECORD_FIELDS + ("track", "error")


def _plot(path: Path, rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t0 = rows[0]["t"] if rows else 0
    found = [r for r in rows if r["found"]]
    fig, axes = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True)
    axes[0].plot([r["t"] - t0 for r in found], [r["theta_deg"] for r in found], ".-", ms=3)
    axes[0].set_ylabel("Δθ (deg, + = row turns left)")
    axes[1].plot([r["t"] - t0 for r in found], [100 * r["offset"] for r in found], ".-", ms=3, color="tab:orange")
    axes[1].set_ylabel("ΔLx2 (% of width, + = row left)")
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


def image_connection(reader, topic: str | None, bag: Path):
    """The one image connection to run on (``topic``, or the bag's only image topic); BagError else."""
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
    return images


def bag_image_count(bag: Path, topic: str | None = None) -> tuple[str, int]:
    """(the image topic, its message count) of a bag (``topic``, or its only image topic); BagError else."""
    reader = open_reader(bag)
    try:
        images = image_connection(reader, topic, bag)
        return images[0].topic, sum(c.msgcount for c in images)
    finally:
        reader.close()


def bag_images(bag: Path, topic: str | None = None, wanted: set[int] | None = None):
    """Yield (index, bag time ns, RGB frame, the message before it as an RGB frame or None) for the image
    messages of ``topic`` whose index (in bag order) is in ``wanted`` (None: all); a frame that cannot be
    decoded comes as the DataError that says why, in its place. The message before is decoded only for a
    wanted one: consecutive frames of a drive see one row, so they can be compared (``croprow adapt``)."""
    def rgb_of(data: bytes, msgtype: str):
        msg = decode(store, data, msgtype)
        return compressed_to_rgb(msg) if msgtype.endswith("CompressedImage") else image_to_rgb(msg)

    reader = open_reader(bag)
    try:
        images = image_connection(reader, topic, bag)
        store = typestore()
        before = None  # (msgtype, data) of the last image message
        for index, (conn, stamp, data) in enumerate(reader.messages(connections=images)):
            if wanted is None or index in wanted:
                try:
                    rgb = rgb_of(data, conn.msgtype)
                except DataError as exc:
                    rgb = exc
                try:
                    previous = rgb_of(before[1], before[0]) if before is not None else None
                except DataError:
                    previous = None
                yield index, stamp, rgb, previous
            before = (conn.msgtype, data)
    finally:
        reader.close()


class _Copier:
    """Copies every message to the output bag, with its definition when the type is not built in."""

    def __init__(self, writer: BagWriter, store, log) -> None:
        self.writer, self.store, self.log = writer, store, log
        self.skipped: set[str] = set()

    def copy(self, conn, stamp: int, data: bytes) -> None:
        msgdef = getattr(conn, "msgdef", None)
        if conn.msgtype in self.store.fielddefs:
            self.writer.write(conn.topic, conn.msgtype, stamp, data)
        elif msgdef is not None and getattr(msgdef, "data", None):
            self.writer.write(conn.topic, conn.msgtype, stamp, data, msgdef=msgdef.data,
                              rihs01=getattr(conn, "digest", None))
        elif conn.msgtype not in self.skipped:
            self.skipped.add(conn.msgtype)
            print(f"warning: {conn.topic}: unknown message type {conn.msgtype} without a definition; not copied",
                  file=self.log)


def detect_frame(detector: CropRowDetector, writer: BagWriter, msg, msgtype: str, stamp: int,
                 overlays: bool, tracker: RowTracker | None = None) -> dict:
    """Detect the row in one image message (gated by ``tracker`` when given), write its line (and
    overlay) at the image's bag time."""
    from rclpy.serialization import serialize_message

    from croprow_msgs_py.line_msg import line_to_msg

    rgb = compressed_to_rgb(msg) if msgtype.endswith("CompressedImage") else image_to_rgb(msg)
    det = detector.detect(rgb)
    hdr = msg.header
    line = det.to_line(hdr.stamp.sec, hdr.stamp.nanosec, hdr.frame_id or names.CAMERA_OPTICAL_FRAME)
    verdict = None
    if tracker is not None:
        line, verdict = tracker.update(line)
    writer.write(names.LINE, "geometry_msgs/msg/PolygonStamped", stamp, serialize_message(line_to_msg(line)))
    if overlays:
        from builtin_interfaces.msg import Time

        img = draw_detection(rgb, det, detector.tsm)
        ov = numpy_to_image(img, "rgb8", Time(sec=hdr.stamp.sec, nanosec=hdr.stamp.nanosec), hdr.frame_id)
        writer.write(names.OVERLAY, "sensor_msgs/msg/Image", stamp, serialize_message(ov))
    row = {"t": stamp / 1e9, **line.record()}
    if verdict is not None:
        row["track"] = verdict.value
    row.update(frame_notes(detector, det, rgb))  # the .jsonl says so: the network finds rows by their colour
    return row


def use_camera_info(reader, store, detector: CropRowDetector, log) -> None:
    """The ground geometry from the bag's first CameraInfo, as the live node does (else the fov)."""
    from .ground import GroundCamera

    infos = [c for c in reader.connections if c.msgtype == "sensor_msgs/msg/CameraInfo"]
    if not infos:  # (rosbags reads every connection when given none)
        return
    for _, _, data in reader.messages(connections=infos[:1]):
        try:
            msg = decode(store, data, "sensor_msgs/msg/CameraInfo")
            detector.camera = GroundCamera.from_k(int(msg.width), int(msg.height), msg.k, detector.mount)
            print(f"ground geometry from {infos[0].topic}: {msg.width}x{msg.height}, fx {msg.k[0]:.1f}", file=log)
        except ValueError as exc:  # DataError, or a K that is no pinhole matrix
            print(f"warning: {infos[0].topic} not used ({exc}); field-of-view intrinsics", file=log)
        return


def write_summaries(out: Path, rows: list[dict]) -> None:
    """OUT.jsonl, OUT.csv (one row per frame) and OUT.png (Δθ and ΔLx2 over time)."""
    base = out.with_suffix("")
    with open(f"{base}.jsonl", "w") as fh:
        for r in rows:
            fh.write(json.dumps(r) + "\n")
    with open(f"{base}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(CSV_FIELDS), extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    _plot(Path(f"{base}.png"), rows)


def bag_detect(bag: Path, out: Path, topic: str | None = None, overlays: bool = False,
               detector: CropRowDetector | None = None, storage: str | None = None, progress: bool = True,
               log=sys.stderr, tracker: RowTracker | None = None) -> dict:
    """Detect rows in every image message; copies the bag, adds the line (and overlay) topics.
    ``tracker``: gate each frame against the last frames' row (as the node does); None: each on its own."""
    from tqdm import tqdm

    reader = open_reader(bag)
    try:
        images = image_connection(reader, topic, bag)
        detector = detector or CropRowDetector()
        store = typestore()
        use_camera_info(reader, store, detector, log)
        writer = BagWriter(out, storage or storage_of(bag))
        copier = _Copier(writer, store, log)
        image_ids = {c.id for c in images}
        rows: list[dict] = []
        bar = tqdm(total=sum(c.msgcount for c in images), desc="bag detect", unit="frame", disable=not progress,
                   file=log)
        t_start = time.perf_counter()
        try:
            for conn, stamp, data in reader.messages():
                copier.copy(conn, stamp, data)
                if conn.id not in image_ids:
                    continue
                bar.update(1)
                try:
                    rows.append(detect_frame(detector, writer, decode(store, data, conn.msgtype),
                                             conn.msgtype, stamp, overlays, tracker))
                except DataError as exc:
                    rows.append({"t": stamp / 1e9, "found": False, "error": str(exc)})
                    print(f"warning: frame at {stamp / 1e9:.3f}s skipped: {exc}", file=log)
            elapsed = time.perf_counter() - t_start
            writer.close()
        except BaseException:
            writer.abort()
            raise
        finally:
            bar.close()
    finally:
        reader.close()
    write_summaries(out, rows)
    bad = sum("error" in r for r in rows)
    return {"bag": str(bag), "out": str(out), "image_topic": images[0].topic, "detector": detector.describe(),
            "frames": len(rows),
            "rows_found": sum(bool(r["found"]) for r in rows), "bad_frames": bad,
            "gated_frames": sum(r.get("track") == "gated" for r in rows),
            "colourless_frames": sum(bool(r.get("colourless")) for r in rows),
            "pale_frames": sum("colour_gain" in r for r in rows),
            "blue_frames": sum("blue_gain" in r for r in rows),
            "mirrored_frames": sum(bool(r.get("mirrored")) for r in rows),
            "frames_per_s": len(rows) / elapsed if elapsed > 0 else 0.0}
