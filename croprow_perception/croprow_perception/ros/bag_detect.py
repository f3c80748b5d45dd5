"""``croprow bag detect``: run perception offline on every image of a bag; write a new bag + summary."""
from __future__ import annotations

import csv
import json
import sys
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from croprow_msgs_py import names
from croprow_msgs_py.bags import (
    IMAGE_TYPES,
    BagWriter,
    choose_image_topic,
    decode,
    open_reader,
    storage_of,
    typestore,
)
from croprow_msgs_py.config import setting
from croprow_msgs_py.errors import BagError, DataError
from croprow_msgs_py.image_conv import compressed_to_rgb, compressed_to_rgb_scaled, image_to_rgb, numpy_to_image
from croprow_msgs_py.line import RECORD_FIELDS

from ..detector import CropRowDetector, Detection, Prepared, gain_notes
from ..rowline.overlay import draw_detection
from ..rowline.tracking import RowTracker

# t: bag receive time (s); then CropRowLine.record(); track: the tracker's verdict (--track)
CSV_FIELDS = ("t",) + RECORD_FIELDS + ("track", "error")
LOOKAHEAD_BATCHES = 2  # batches decoded ahead of the one in the network
NETWORK_THREADS = 1  # the torch threads of each network worker unless --threads says otherwise


@dataclass(frozen=True)
class OfflineParams:
    """How ``croprow bag detect`` feeds frames to the network (``offline.*``); the lines are the same whatever
    these are (tests/test_bag_detect.py)."""

    batch: int = setting(16, "frames through the network as one batch", 1, 1024)
    decode_threads: int = setting(1, "threads decoding and preparing the next frames while the network runs "
                                     "(0: on the network's thread, one frame after another)", 0, 64)
    network_workers: int = setting(2, "batches through the network at once, each on a thread of its own with the "
                                      "network's torch threads (0: on the thread that writes the lines)", 0, 16)
    reduced_decode: bool = setting(True, "decode JPEG at the smallest 1/2, 1/4, 1/8 scale the network's input "
                                         "allows, as the live node's reduced_decode (the same lines as the node)")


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
    """The connections of the image topic to run on: ``topic``, else bags.choose_image_topic's choice."""
    topics = {}
    for c in reader.connections:
        topics.setdefault(c.topic, {"topic": c.topic, "msgtype": c.msgtype, "count": 0})["count"] += c.msgcount
    chosen = choose_image_topic(list(topics.values()), topic, bag)
    return [c for c in reader.connections if c.topic == chosen["topic"] and c.msgtype in IMAGE_TYPES]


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
    """Copies every message to the output bag, with its definition when the type is not built in; an old
    bag's lines and mission states as the typed messages (bags.upgrade_of), so that a topic holds one type."""

    def __init__(self, writer: BagWriter, store, log) -> None:
        self.writer, self.store, self.log = writer, store, log
        self.skipped: set[str] = set()

    def copy(self, conn, stamp: int, data: bytes) -> None:
        from croprow_msgs_py.bags import upgrade_of
        from croprow_msgs_py.errors import DataError

        msgdef = getattr(conn, "msgdef", None)
        if (upgrade := upgrade_of(conn.topic, conn.msgtype)) is not None:
            try:
                self.writer.write(conn.topic, upgrade.new_type, stamp, upgrade.convert(data))
            except DataError as exc:
                print(f"warning: {conn.topic}: a recorded message at {stamp / 1e9:.3f}s not copied: {exc}",
                      file=self.log)
        elif conn.msgtype in self.store.fielddefs:
            self.writer.write(conn.topic, conn.msgtype, stamp, data)
        elif msgdef is not None and getattr(msgdef, "data", None):
            self.writer.write(conn.topic, conn.msgtype, stamp, data, msgdef=msgdef.data,
                              rihs01=getattr(conn, "digest", None))
        elif conn.msgtype not in self.skipped:
            self.skipped.add(conn.msgtype)
            print(f"warning: {conn.topic}: unknown message type {conn.msgtype} without a definition; not copied",
                  file=self.log)


@dataclass
class _Decoded:
    """One image message made ready for the network on a decoding thread."""

    header: object  # std_msgs/Header of the image message
    rgb: np.ndarray | None  # as decoded (kept for overlays only)
    size: tuple[int, int]  # the camera frame's (width, height): the line is in its pixels
    prepared: Prepared
    notes: dict  # detector.gain_notes: colourless, colour_gain, blue_gain
    ms: float  # decoding and preparing


def decode_frame(detector: CropRowDetector, store, data: bytes, msgtype: str, reduced: bool = True,
                 keep_rgb: bool = False) -> _Decoded:
    """Deserialise one image message and prepare the network's input, as the live node does: a JPEG decoded at
    the smallest 1/2, 1/4, 1/8 scale the network's input allows (``reduced``; node parameter reduced_decode).
    Safe on several threads at once (cv2 and the compiled kernels let go of the GIL); DataError for a bad one."""
    t0 = time.perf_counter()
    msg = decode(store, data, msgtype)
    if msgtype.endswith("CompressedImage"):
        rgb, size = compressed_to_rgb_scaled(msg, detector.size if reduced else None)
    else:
        rgb = image_to_rgb(msg)
        size = (rgb.shape[1], rgb.shape[0])
    prepared = detector.prepare_frame(rgb)
    notes = gain_notes(rgb, prepared.colour_gain, prepared.blue_gain)
    return _Decoded(msg.header, rgb if keep_rgb else None, size, prepared, notes, (time.perf_counter() - t0) * 1000)


def _decode_or_error(*args) -> _Decoded | DataError:
    try:
        return decode_frame(*args)
    except DataError as exc:  # a bad frame is counted and reported, never the end of the run
        return exc


class _Done:
    """A call made at once, with a future's ``result`` (``decode_threads`` 0: on the network's thread)."""

    def __init__(self, fn, *args) -> None:
        self._result = fn(*args)

    def result(self):
        return self._result


def write_detection(detector: CropRowDetector, writer: BagWriter, frame: _Decoded, det: Detection, stamp: int,
                    overlays: bool, tracker: RowTracker | None = None) -> dict:
    """Write one frame's line (gated by ``tracker`` when given; and overlay) at the image's bag time; its record."""
    from rclpy.serialization import serialize_message

    from croprow_msgs_py.line_msg import LINE_TYPE, encode_line

    hdr = frame.header
    det.latency_ms += frame.ms
    line = det.to_line(hdr.stamp.sec, hdr.stamp.nanosec, hdr.frame_id or names.CAMERA_OPTICAL_FRAME)
    verdict = None
    if tracker is not None:
        line, verdict = tracker.update(line)
    writer.write(names.LINE, LINE_TYPE, stamp, serialize_message(encode_line(line)))
    if overlays:
        from builtin_interfaces.msg import Time

        rgb = frame.rgb
        if (rgb.shape[1], rgb.shape[0]) != (det.width, det.height):  # decoded smaller: as the node draws it
            rgb = cv2.resize(rgb, (det.width, det.height), interpolation=cv2.INTER_LINEAR)
        img = draw_detection(rgb, det, detector.tsm)
        ov = numpy_to_image(img, "rgb8", Time(sec=hdr.stamp.sec, nanosec=hdr.stamp.nanosec), hdr.frame_id)
        writer.write(names.OVERLAY, "sensor_msgs/msg/Image", stamp, serialize_message(ov))
    row = {"t": stamp / 1e9, **line.record()}
    if verdict is not None:
        row["track"] = verdict.value
    row.update(frame.notes)  # the .jsonl says so: the network finds rows by their colour
    if det.mirrored:
        row["mirrored"] = True
    return row


def use_camera_info(reader, store, detector: CropRowDetector, log) -> None:
    """The ground geometry from the bag's first CameraInfo, as the live node does (else the fov)."""
    from ..ground.ground import GroundCamera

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


def bags_in(path: Path) -> list[Path]:
    """The bags to run on: ``path`` itself when it is a bag (or its .mcap/.db3 file), else every bag folder
    directly in it (by name); BagError when there is none."""
    path = Path(path)
    if (path.is_file() and path.suffix in (".mcap", ".db3")) or (path / "metadata.yaml").is_file() \
            or not path.is_dir():
        return [path]  # (open_reader says what is wrong with a path that is no bag)
    bags = sorted(p for p in path.iterdir() if (p / "metadata.yaml").is_file())
    if not bags:
        raise BagError(f"{path} is not a rosbag2 bag (no metadata.yaml) and holds none")
    return bags


def _chunks(reader, image_ids: set[int], batch: int):
    """The bag's messages in order, cut after every ``batch``-th image message."""
    chunk, images = [], 0
    for conn, stamp, data in reader.messages():
        chunk.append((conn, stamp, data))
        if conn.id in image_ids:
            images += 1
            if images == batch:
                yield chunk
                chunk, images = [], 0
    if chunk:
        yield chunk


def bag_detect(bag: Path, out: Path, topic: str | None = None, overlays: bool = False,
               detector: CropRowDetector | None = None, storage: str | None = None, progress: bool = True,
               log=sys.stderr, tracker: RowTracker | None = None, offline: OfflineParams = OfflineParams(),
               bar=None) -> dict:
    """Detect rows in every image message; copies the bag, adds the line (and overlay) topics.
    ``tracker``: gate each frame against the last frames' row (as the node does); None: each on its own.
    ``offline``: batches through the network and decoding threads (the lines as one frame at a time);
    ``bar``: a tqdm bar to advance (several bags, one bar) instead of one of its own."""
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
        own_bar = bar is None
        if own_bar:
            bar = tqdm(total=sum(c.msgcount for c in images), desc="bag detect", unit="frame",
                       disable=not progress, file=log)
        t_start = time.perf_counter()
        decoding = ThreadPoolExecutor(offline.decode_threads or 1, thread_name_prefix="croprow-decode")
        network = ThreadPoolExecutor(offline.network_workers or 1, thread_name_prefix="croprow-network")
        decode_on = decoding.submit if offline.decode_threads else _Done
        network_on = network.submit if offline.network_workers else _Done
        threads = torch.get_num_threads()
        chooser = detector.thread_chooser
        if offline.network_workers > 1:
            detector.thread_chooser = None  # it times one pass at a time: several at once would mislead it

        def detect(frames: list) -> list:
            """The chunk's frames once decoded (DataError for a bad one), with the Detection of each good one."""
            frames = [f.result() for f in frames]
            if torch.get_num_threads() != threads:  # each OS thread has its own count (OpenMP's)
                torch.set_num_threads(threads)
            good = [f for f in frames if isinstance(f, _Decoded)]
            dets = iter(detector.find_batch([f.prepared.x for f in good], [f.size for f in good]))
            return [(f, next(dets) if isinstance(f, _Decoded) else None) for f in frames]

        def start(chunk) -> tuple:
            frames = [decode_on(_decode_or_error, detector, store, data, conn.msgtype, offline.reduced_decode,
                                overlays) for conn, _, data in chunk if conn.id in image_ids]
            return chunk, network_on(detect, frames)

        def finish(chunk, detected) -> None:
            """Copy the chunk's messages and write each image's line after it, in the bag's order."""
            done = iter(detected.result())
            for conn, stamp, data in chunk:
                copier.copy(conn, stamp, data)
                if conn.id not in image_ids:
                    continue
                frame, det = next(done)
                if det is not None:
                    rows.append(write_detection(detector, writer, frame, det, stamp, overlays, tracker))
                else:
                    rows.append({"t": stamp / 1e9, "found": False, "error": str(frame)})
                    print(f"warning: frame at {stamp / 1e9:.3f}s skipped: {frame}", file=log)
                bar.update(1)

        try:
            # the next chunks decode on their threads while the network runs on earlier ones, and this thread
            # writes the lines of the earliest
            ahead: deque = deque()
            for chunk in _chunks(reader, image_ids, offline.batch):
                ahead.append(start(chunk))
                if len(ahead) > LOOKAHEAD_BATCHES + offline.network_workers:
                    finish(*ahead.popleft())
            while ahead:
                finish(*ahead.popleft())
            elapsed = time.perf_counter() - t_start
            writer.close()
        except BaseException:
            decoding.shutdown(cancel_futures=True)
            network.shutdown(cancel_futures=True)
            writer.abort()
            raise
        finally:
            decoding.shutdown()
            network.shutdown()
            detector.thread_chooser = chooser
            if own_bar:
                bar.close()
    finally:
        reader.close()
    write_summaries(out, rows)
    bad = sum("error" in r for r in rows)
    return {"bag": str(bag), "out": str(out), "image_topic": images[0].topic, "detector": detector.describe(),
            "decode": "reduced" if offline.reduced_decode else "full", "batch": offline.batch,
            "decode_threads": offline.decode_threads, "network_workers": offline.network_workers,
            "network_threads": torch.get_num_threads(),
            "frames": len(rows),
            "rows_found": sum(bool(r["found"]) for r in rows), "bad_frames": bad,
            "gated_frames": sum(r.get("track") == "gated" for r in rows),
            "colourless_frames": sum(bool(r.get("colourless")) for r in rows),
            "pale_frames": sum("colour_gain" in r for r in rows),
            "blue_frames": sum("blue_gain" in r for r in rows),
            "mirrored_frames": sum(bool(r.get("mirrored")) for r in rows),
            "seconds": elapsed,
            "frames_per_s": len(rows) / elapsed if elapsed > 0 else 0.0}


COUNTS = ("frames", "rows_found", "bad_frames", "gated_frames", "colourless_frames", "pale_frames", "blue_frames",
          "mirrored_frames")


def detect_bags(path: Path, out: Path, topic: str | None = None, overlays: bool = False,
                detector: CropRowDetector | None = None, storage: str | None = None, progress: bool = True,
                log=sys.stderr, track: bool = False, offline: OfflineParams = OfflineParams()) -> dict:
    """``bag_detect`` on one bag (``out`` its output bag) or on every bag in the folder ``path`` (``out`` a
    folder: OUT/NAME and its summaries for each bag NAME), under one progress bar; a folder's summary adds the
    bags' counts up (``bags``: each one's own). ``track``: a tracker for each bag, as the node gates frames."""
    from tqdm import tqdm

    bags = bags_in(path)
    if len(bags) == 1 and bags[0] == Path(path):
        return bag_detect(bags[0], out, topic, overlays, detector, storage, progress, log,
                          RowTracker() if track else None, offline)
    detector = detector or CropRowDetector()
    total = 0
    for bag in bags:  # every bag checked (and its frames counted) before the first is run
        reader = open_reader(bag)
        try:
            total += sum(c.msgcount for c in image_connection(reader, topic, bag))
        finally:
            reader.close()
    out.mkdir(parents=True, exist_ok=True)
    summaries = []
    with tqdm(total=total, desc="bag detect", unit="frame", disable=not progress, file=log) as bar:
        for bag in bags:
            bar.set_postfix_str(bag.name)
            detector.camera = None  # each bag's own CameraInfo (or the field of view)
            summaries.append(bag_detect(bag, out / bag.name, topic, overlays, detector, storage, progress, log,
                                        RowTracker() if track else None, offline, bar))
    seconds = sum(s["seconds"] for s in summaries)
    first = summaries[0]
    return {"bags": summaries, "out": str(out), "detector": first["detector"], "decode": first["decode"],
            **{k: first[k] for k in ("batch", "decode_threads", "network_workers", "network_threads")},
            **{k: sum(s[k] for s in summaries) for k in COUNTS}, "seconds": seconds,
            "frames_per_s": sum(s["frames"] for s in summaries) / seconds if seconds > 0 else 0.0}
