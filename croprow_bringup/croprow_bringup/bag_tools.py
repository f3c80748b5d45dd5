"""The bag tools: ``croprow bag record`` (live topics into a bag), ``bag info``'s text and what
``croprow launch replay`` plays of a bag; the bag files themselves are croprow_msgs_py.bags."""
from __future__ import annotations

import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from croprow_msgs_py import names
from croprow_msgs_py.bags import BagWriter, choose_image_topic

# what `croprow launch replay` plays beside the chosen image: the sensors of a D435i on a Husky
SENSOR_TYPES = ("sensor_msgs/msg/CameraInfo", "sensor_msgs/msg/Imu", "nav_msgs/msg/Odometry", "tf2_msgs/msg/TFMessage")


def format_info(info: dict) -> str:
    lines = [f"Files:             {info['path']}", f"Storage id:        {info['storage']}",
             f"Compression:       {info['compression']}",
             f"Duration:          {info['duration_s']:.3f}s", f"Messages:          {info['messages']}",
             "Topic information:"]
    for t in info["topics"]:
        lines.append(f"  Topic: {t['topic']} | Type: {t['msgtype']} | Count: {t['count']} | Serialization Format: cdr")
    return "\n".join(lines)


@dataclass(frozen=True)
class ReplayPlan:
    """What ``croprow launch replay`` plays of a bag, and what perception and the controller listen to."""

    image: dict  # the chosen image topic ({topic, msgtype, count})
    camera_info: str | None  # the CameraInfo beside it
    odometry: str | None  # the robot's odometry (Clearpath: the EKF's …/odom/filtered first)
    topics: tuple[str, ...]  # replayed: the image, its camera_info, every IMU, TF and odometry topic
    skipped: tuple[str, ...]  # not replayed: other images, the bag's own outputs (lines, cmd_vel), its /clock

    @property
    def compressed(self) -> bool:
        return self.image["msgtype"].endswith("CompressedImage")


def replay_plan(topics: list[dict], image_topic: str | None = None, bag: Path | str = "") -> ReplayPlan:
    """The chosen image with the sensors of the robot that recorded it; the replay's own /clock, from
    bag time, replaces a recorded one, and recorded croprow outputs must not mix with the live nodes'."""
    image = choose_image_topic(topics, image_topic, bag)
    sensors = [t for t in topics if t["msgtype"] in SENSOR_TYPES and t["topic"] != names.CLOCK]
    infos = [t["topic"] for t in sensors if t["msgtype"] == "sensor_msgs/msg/CameraInfo"]
    stream = image["topic"].removesuffix("/compressed")
    sibling = stream.rsplit("/", 1)[0] + "/camera_info"
    info = sibling if sibling in infos else (infos[0] if len(infos) == 1 else None)
    odoms = sorted(t["topic"] for t in sensors if t["msgtype"] == "nav_msgs/msg/Odometry")
    odom = next((o for o in odoms if o.endswith("/odom/filtered")), odoms[0] if odoms else None)
    # the other streams' camera_info stay out with their images
    played = {image["topic"], *(t["topic"] for t in sensors if t["msgtype"] != "sensor_msgs/msg/CameraInfo")}
    played |= {info} if info else set()
    return ReplayPlan(image, info, odom, tuple(t["topic"] for t in topics if t["topic"] in played),
                      tuple(t["topic"] for t in topics if t["topic"] not in played))


def record(out: Path, topics: list[str] | None, storage: str = "mcap", duration: float | None = None,
           discovery: float = 2.0, log=sys.stderr, stop: threading.Event | None = None,
           compression: str = "none") -> int:
    """Record live topics (all discovered when ``topics`` is None) until Ctrl-C, ``stop`` or ``duration``."""
    import queue

    from rclpy.executors import ExternalShutdownException

    from croprow_msgs_py.probe import Probe

    from .msgtypes import get_message

    writer = BagWriter(out, storage, compression)  # written from this thread only (sqlite3 objects are thread-bound)
    probe = Probe("croprow_bag_record")
    pending: queue.SimpleQueue = queue.SimpleQueue()
    subscribed: set[str] = set()
    stop = stop or threading.Event()
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    def adapted_qos(topic: str) -> QoSProfile:
        """Reliable when every publisher is reliable (lossless), else best effort (like ros2 bag)."""
        pubs = probe.node.get_publishers_info_by_topic(topic)
        reliable = bool(pubs) and all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in pubs)
        return QoSProfile(depth=100,
                          reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT)

    def subscribe_new() -> None:
        for topic, types in probe.node.get_topic_names_and_types():
            if topic in subscribed or (topics and topic not in topics) or topic in ("/rosout", "/parameter_events"):
                continue
            if not probe.node.get_publishers_info_by_topic(topic):
                continue  # only subscribers so far: wait for a publisher to choose a matching QoS
            try:
                cls = get_message(types[0])
            except LookupError:
                print(f"warning: {topic}: type {types[0]} is not installed; not recorded", file=log)
                subscribed.add(topic)
                continue

            def cb(data, _t=topic, _ty=types[0]):
                pending.put((_t, _ty, time.time_ns(), data))

            probe.node.create_subscription(cls, topic, cb, adapted_qos(topic), raw=True)
            subscribed.add(topic)
            print(f"recording {topic} [{types[0]}]", file=log)

    def drain() -> None:
        while True:
            try:
                writer.write(*pending.get_nowait())
            except queue.Empty:
                return

    ok = False
    try:
        t0 = time.monotonic()
        last_scan = 0.0
        while not stop.is_set() and probe.context.ok() and (duration is None or time.monotonic() - t0 < duration):
            if time.monotonic() - last_scan > 0.5:
                subscribe_new()
                last_scan = time.monotonic()
            drain()
            time.sleep(0.02)
        ok = True
    except (KeyboardInterrupt, ExternalShutdownException):
        ok = True
    finally:
        stop.set()
        probe.close()
        if ok:
            drain()  # nothing buffered is lost
            writer.close()
        else:
            writer.abort()
    if topics:
        missing = [t for t in topics if t not in subscribed]
        if missing:
            print(f"warning: never saw topic(s) {', '.join(missing)}", file=log)
    print(f"wrote {writer.count} messages to {out}", file=log)
    return writer.count
