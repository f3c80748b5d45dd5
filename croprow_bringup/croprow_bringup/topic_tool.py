"""``croprow topic list | echo | hz`` on plain rclpy (no ros2cli wheels exist)."""
from __future__ import annotations

import csv
import json
import sys
import time
from collections import deque

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from croprow_msgs_py import names
from croprow_msgs_py.errors import GraphError
from croprow_msgs_py.line_msg import LINE_TYPES, LineMessageError, decode_line
from croprow_msgs_py.mission_msg import JSON_MISSION_TYPE, MISSION_TYPE, MissionMessageError, decode_mission

from .msgtypes import flatten, get_message, to_data

_SENSORISH = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)


def summarise(topic: str, type_str: str, msg):
    """What echo prints: croprow lines decoded (either message type: the line record), images as one line,
    other messages as data."""
    if type_str in LINE_TYPES:
        try:
            return decode_line(msg).record()
        except LineMessageError:
            pass
    if type_str == MISSION_TYPE or (type_str == JSON_MISSION_TYPE and topic == names.MISSION):
        try:
            return decode_mission(msg)  # the controller's mission state, either type: print it as the record
        except MissionMessageError:
            pass
    stamp = getattr(getattr(msg, "header", None), "stamp", None)
    st = f"{stamp.sec}.{stamp.nanosec:09d}" if stamp is not None else None
    if type_str == "sensor_msgs/msg/Image":
        return {"stamp": st, "frame_id": msg.header.frame_id, "width": msg.width, "height": msg.height,
                "encoding": msg.encoding, "step": msg.step, "bytes": len(msg.data)}
    if type_str == "sensor_msgs/msg/CompressedImage":
        return {"stamp": st, "frame_id": msg.header.frame_id, "format": msg.format, "bytes": len(msg.data)}
    return to_data(msg)


class _Graph:
    def __init__(self, name: str) -> None:
        rclpy.init(args=None)
        self.node = rclpy.create_node(name, start_parameter_services=False)

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown()

    def spin_until(self, done, timeout: float | None = None) -> None:
        """Spin until ``done()`` is true, ``timeout`` passes, or Ctrl-C/SIGTERM."""
        end = None if timeout is None else time.monotonic() + timeout
        try:
            while rclpy.ok() and not done() and (end is None or time.monotonic() < end):
                rclpy.spin_once(self.node, timeout_sec=0.05)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass

    def wait_for_type(self, topic: str, timeout: float) -> str | None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            types = dict(self.node.get_topic_names_and_types())
            if topic in types and types[topic]:
                return types[topic][0]
            rclpy.spin_once(self.node, timeout_sec=0.1)
        return None


def list_topics(show_types: bool = True, wait: float = 1.5, settle: float = 1.0) -> list[tuple[str, str]]:
    """Topics seen after ``wait`` s of discovery, waiting on (up to 3·wait more) while the list still
    grows: on a busy machine other participants announce themselves late."""
    g = _Graph("croprow_topic_list")
    try:
        start = time.monotonic()
        seen: list = []
        changed = start
        while True:
            rclpy.spin_once(g.node, timeout_sec=0.1)
            now = time.monotonic()
            topics = sorted(g.node.get_topic_names_and_types())
            if topics != seen:
                seen, changed = topics, now
            if now - start >= wait and (now - changed >= settle or now - start >= 4 * wait):
                break
        return [(t, ", ".join(ts)) for t, ts in seen]
    finally:
        g.close()


def _resolve_type(g: _Graph, topic: str, type_str: str | None, wait: float) -> str:
    type_str = type_str or g.wait_for_type(topic, wait)
    if type_str is None:
        known = ", ".join(t for t, _ in sorted(g.node.get_topic_names_and_types())) or "none"
        raise GraphError(f"topic {topic} not found within {wait:.0f} s (topics seen: {known})")
    return type_str


def echo(topic: str, type_str: str | None = None, count: int | None = None, as_csv: bool = False,
         wait: float = 5.0, out=sys.stdout, reliable: bool = False) -> int:
    """Print messages of ``topic`` (JSON lines, or CSV with a header); returns how many were printed."""
    g = _Graph("croprow_topic_echo")
    try:
        type_str = _resolve_type(g, topic, type_str, wait)
        cls = get_message(type_str)
        printed = [0]
        writer: list = []

        def cb(msg):
            if count is not None and printed[0] >= count:
                return
            data = summarise(topic, type_str, msg)
            if as_csv:
                flat = flatten(data) if isinstance(data, dict) else {"value": data}
                if not writer:
                    writer.append(csv.DictWriter(out, fieldnames=list(flat), extrasaction="ignore"))
                    writer[0].writeheader()
                writer[0].writerow(flat)
            else:
                out.write(json.dumps(data, default=str) + "\n")
            out.flush()
            printed[0] += 1

        qos = QoSProfile(depth=10) if reliable else _SENSORISH
        g.node.create_subscription(cls, topic, cb, qos)
        g.spin_until(lambda: count is not None and printed[0] >= count)
        return printed[0]
    finally:
        g.close()


# FastDDS's default shared-memory segment; a bigger message from a stock publisher goes as UDP fragments,
# and ≈ 2/3 of 2.7 MB frames were lost that way here (croprow bench graph --publisher outside)
STOCK_SHM_SEGMENT = 512 * 1024


def hz(topic: str, type_str: str | None = None, window: int = 100, duration: float | None = None,
       wait: float = 5.0, out=sys.stdout) -> dict:
    """Print the receive rate of ``topic`` once a second; returns the last figures."""
    g = _Graph("croprow_topic_hz")
    try:
        type_str = _resolve_type(g, topic, type_str, wait)
        times: deque[float] = deque(maxlen=window)
        sizes: deque[int] = deque(maxlen=window)

        def on_message(raw: bytes) -> None:  # serialized: counting needs no deserialisation
            times.append(time.monotonic())
            sizes.append(len(raw))
        g.node.create_subscription(get_message(type_str), topic, on_message, _SENSORISH, raw=True)
        last_print = [time.monotonic()]
        stats: dict = {}
        warned: list = []

        def report() -> bool:
            now = time.monotonic()
            if now - last_print[0] >= 1.0 and len(times) > 1:
                gaps = [b - a for a, b in zip(list(times)[:-1], list(times)[1:])]
                mean = sum(gaps) / len(gaps)
                stats.update(topic=topic, rate_hz=1 / mean if mean > 0 else 0.0, min_s=min(gaps),
                             max_s=max(gaps), window=len(times), mean_bytes=sum(sizes) / len(sizes))
                out.write(f"average rate: {stats['rate_hz']:.2f} Hz  min {stats['min_s']:.4f} s  "
                          f"max {stats['max_s']:.4f} s  window {len(times)}  "
                          f"size {stats['mean_bytes'] / 1024:.0f} KB\n")
                if stats["mean_bytes"] > STOCK_SHM_SEGMENT and not warned:
                    warned.append(True)
                    out.write(f"note: messages over {STOCK_SHM_SEGMENT // 1024} KB do not fit stock FastDDS's shared "
                              "memory segment: a publisher on stock settings loses most of them "
                              "(docs/user/robot.md, 'Raw frames or JPEG: the DDS segment')\n")
                out.flush()
                last_print[0] = now
            return False

        g.spin_until(report, duration)
        return stats
    finally:
        g.close()


__all__ = ["list_topics", "echo", "hz", "summarise", "names"]
