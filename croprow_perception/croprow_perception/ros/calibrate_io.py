"""``croprow calibrate``: the calibration window from live topics or a bag, the result and its file."""
from __future__ import annotations

import argparse
import math
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from croprow_msgs_py import names
from croprow_msgs_py.config import add_flags, from_flags
from croprow_msgs_py.errors import CalibrationError, ConfigError, DataError, GraphError
from croprow_msgs_py.plugins import renamed

from ..ground.calibration import CalibrationParams, Intrinsics, calibrate, mount_params, params_yaml, report

MAX_DEPTH_FRAMES = 10  # the per-pixel median of this many frames; more only cost memory

IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
IMU = "sensor_msgs/msg/Imu"
ODOMETRY = "nav_msgs/msg/Odometry"


@dataclass
class Topics:
    depth: str = names.CAMERA_DEPTH
    depth_info: str = names.CAMERA_DEPTH_INFO
    color_info: str = names.CAMERA_INFO  # the aligned depth's intrinsics are the colour camera's
    imu: str = names.CAMERA_IMU
    odom: str = names.ODOM  # "" = none


@dataclass
class Window:
    """The messages of one calibration window, as arrays."""

    depth: deque = field(default_factory=lambda: deque(maxlen=MAX_DEPTH_FRAMES))
    depth_seen: int = 0
    intrinsics: Intrinsics | None = None
    intrinsics_from: str = ""
    accel: list = field(default_factory=list)
    gyro: list = field(default_factory=list)
    speeds: list = field(default_factory=list)

    def add_depth(self, msg) -> None:
        from croprow_msgs_py.image_conv import image_to_numpy

        if msg.encoding not in ("16UC1", "mono16"):
            raise DataError(f"depth image encoding {msg.encoding!r}: 16UC1 millimetres expected "
                            "(realsense2_camera's aligned_depth_to_color/image_raw)")
        self.depth.append(image_to_numpy(msg).copy())
        self.depth_seen += 1

    def add_info(self, msg, topic: str, topics: Topics) -> None:
        # the aligned depth's own camera_info wins over the colour camera's
        if self.intrinsics is None or (topic == topics.depth_info and self.intrinsics_from != topic):
            self.intrinsics = Intrinsics.from_k(msg.width, msg.height, msg.k)
            self.intrinsics_from = topic

    def add_imu(self, msg) -> None:
        a, g = msg.linear_acceleration, msg.angular_velocity
        self.accel.append((a.x, a.y, a.z))
        self.gyro.append((g.x, g.y, g.z))

    def add_odom(self, msg) -> None:
        t = msg.twist.twist.linear
        self.speeds.append(math.hypot(t.x, t.y))

    def summary(self) -> str:
        return f"{len(self.accel)} IMU samples, {self.depth_seen} depth frames"

    def solve(self, topics: Topics, params: CalibrationParams):
        if not self.accel:
            raise CalibrationError(f"no IMU samples on {topics.imu}: start realsense2_camera with enable_accel:=true "
                                   "enable_gyro:=true unite_imu_method:=2 (or name the topic with --imu-topic)")
        if not self.depth_seen:
            raise CalibrationError(f"no depth images on {topics.depth}: start realsense2_camera with "
                                   "align_depth.enable:=true (or name the topic with --depth-topic)")
        if self.intrinsics is None:
            raise CalibrationError(f"no camera_info on {topics.depth_info} or {topics.color_info}: the depth "
                                   "cannot be back-projected without the intrinsics")
        return calibrate(list(self.depth), self.intrinsics, np.array(self.accel), np.array(self.gyro),
                         self.speeds or None, params)


def window_from_bag(path: Path, topics: Topics, skip_s: float = 0.0, seconds: float | None = None,
                    log=sys.stderr) -> Window:
    """The window ``skip_s`` s after the bag's first message, ``seconds`` long (None: to the end)."""
    from croprow_msgs_py.bags import decode, open_reader, typestore

    reader = open_reader(path)
    try:
        wanted = {topics.depth: IMAGE, topics.depth_info: CAMERA_INFO, topics.color_info: CAMERA_INFO,
                  topics.imu: IMU}
        if topics.odom:
            wanted[topics.odom] = ODOMETRY
        conns = [c for c in reader.connections if c.topic in wanted]
        for c in conns:
            if c.msgtype != wanted[c.topic]:
                raise DataError(f"{path}: {c.topic} holds {c.msgtype}, {wanted[c.topic]} expected")
        have = {c.topic for c in reader.connections}
        for t in (topics.depth, topics.imu):
            if t not in have:
                raise CalibrationError(f"{path} has no {t}; it has: {', '.join(sorted(have)) or 'nothing'}")
        start = reader.start_time + int(skip_s * 1e9)
        end = start + int(seconds * 1e9) if seconds is not None else None
        n_depth = sum(c.msgcount for c in conns if c.topic == topics.depth)
        every = max(1, math.ceil(n_depth / MAX_DEPTH_FRAMES)) if seconds is None else 1
        store = typestore()
        win = Window()
        k = 0
        for conn, stamp, data in reader.messages(connections=conns):
            if stamp < start or (end is not None and stamp > end):
                continue
            msg = decode(store, data, conn.msgtype)
            if conn.topic == topics.depth:
                if k % every == 0:
                    win.add_depth(msg)
                k += 1
            elif conn.msgtype == CAMERA_INFO:
                win.add_info(msg, conn.topic, topics)
            elif conn.topic == topics.imu:
                win.add_imu(msg)
            elif conn.topic == topics.odom:
                win.add_odom(msg)
        return win
    finally:
        reader.close()


def window_live(topics: Topics, seconds: float, wait_s: float = 15.0, log=sys.stderr) -> Window:
    """Subscribe and collect for ``seconds`` once IMU and depth arrive (within ``wait_s``)."""
    import threading

    from nav_msgs.msg import Odometry
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import CameraInfo, Image, Imu

    from croprow_msgs_py.probe import Probe

    # best effort takes reliable and best-effort publishers alike (realsense's IMU is best effort)
    sensor = QoSProfile(depth=50, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT)
    win = Window()
    lock = threading.Lock()
    collecting = threading.Event()
    seen = {"depth": 0, "imu": 0}
    errors: list[str] = []

    def on(kind, topic=None):
        def cb(msg):
            with lock:
                if kind in seen:
                    seen[kind] += 1
                if kind == "info":
                    try:
                        win.add_info(msg, topic, topics)
                    except CalibrationError as exc:
                        errors.append(str(exc))
                    return
                if not collecting.is_set():
                    return
                try:
                    {"depth": win.add_depth, "imu": win.add_imu, "odom": win.add_odom}[kind](msg)
                except DataError as exc:
                    errors.append(str(exc))
        return cb

    probe = Probe("croprow_calibrate")
    try:
        n = probe.node
        n.create_subscription(Image, topics.depth, on("depth"), sensor)
        n.create_subscription(CameraInfo, topics.depth_info, on("info", topics.depth_info), sensor)
        n.create_subscription(CameraInfo, topics.color_info, on("info", topics.color_info), sensor)
        n.create_subscription(Imu, topics.imu, on("imu"), sensor)
        if topics.odom:
            n.create_subscription(Odometry, topics.odom, on("odom"), sensor)
        print(f"calibrate: waiting for {topics.imu} and {topics.depth} (stand the robot still on level ground)",
              file=log)
        end = time.monotonic() + wait_s
        while not (seen["depth"] and seen["imu"]):
            if time.monotonic() > end:
                missing = [t for t, k in ((topics.imu, "imu"), (topics.depth, "depth")) if not seen[k]]
                raise GraphError(f"nothing on {' and '.join(missing)} within {wait_s:g} s: is realsense2_camera "
                                 "running with align_depth.enable:=true enable_accel:=true enable_gyro:=true "
                                 "unite_imu_method:=2 (and on this ROS_DOMAIN_ID)?")
            time.sleep(0.05)
        collecting.set()
        t0 = time.monotonic()
        next_report = 1.0
        while (elapsed := time.monotonic() - t0) < seconds:
            if elapsed >= next_report:
                with lock:
                    print(f"calibrate: {elapsed:.0f}/{seconds:g} s, {win.summary()}", file=log, flush=True)
                next_report += 1.0
            time.sleep(0.05)
        collecting.clear()
        with lock:
            if errors:
                raise DataError(errors[0])
            return win
    finally:
        probe.close()


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--bag", type=Path, default=None, help="calibrate from this bag (default: the live topics)")
    p.add_argument("--duration", type=float, default=None,
                   help="window length in s (live: default 5 s; bag: default to the bag's end)")
    renamed(p, "--seconds", "--duration")
    p.add_argument("--skip", type=float, default=0.0, help="bag: start the window this many seconds in")
    p.add_argument("--wait", type=float, default=15.0, help="live: seconds to wait for the first messages")
    p.add_argument("--out-file", type=Path, default=Path("camera_calibration.yaml"), metavar="FILE",
                   help="the ROS 2 parameter file to write (default camera_calibration.yaml)")
    renamed(p, "--out", "--out-file")
    p.add_argument("--node", default=names.PERCEPTION_NODE, help="the node the parameter file is for")
    p.add_argument("--pitch-from", choices=("imu", "ground"), default="imu",
                   help="write the pitch from gravity (imu, default) or from the ground plane's normal (ground)")
    p.add_argument("--depth-topic", default=names.CAMERA_DEPTH)
    p.add_argument("--depth-info-topic", default=names.CAMERA_DEPTH_INFO)
    p.add_argument("--info-topic", default=names.CAMERA_INFO, help="colour camera_info (when depth has none)")
    p.add_argument("--imu-topic", default=names.CAMERA_IMU)
    p.add_argument("--odom-topic", default=names.ODOM, help="odometry to check the robot stands ('' = none)")
    add_flags(p, CalibrationParams, "calibrate", "when the window is trusted, and the ground fit")


def cmd_calibrate(args: argparse.Namespace, log=sys.stderr) -> int:
    params = from_flags(args, CalibrationParams, "calibrate")
    topics = Topics(args.depth_topic, args.depth_info_topic, args.info_topic, args.imu_topic, args.odom_topic)
    if args.duration is not None and not args.duration > 0:
        raise ConfigError("--duration must be > 0")
    if args.skip < 0:
        raise ConfigError("--skip must be >= 0")
    if args.bag is not None:
        win = window_from_bag(args.bag, topics, args.skip, args.duration, log)
        source = str(args.bag)
    else:
        win = window_live(topics, args.duration or 5.0, args.wait, log)
        source = "live topics"
    cal = win.solve(topics, params)
    text = params_yaml(cal, args.node, args.pitch_from, f"croprow calibrate from {source}")
    mount = mount_params(cal, args.pitch_from)
    print(report(cal, args.pitch_from))
    if abs(cal.attitude(args.pitch_from).roll_deg) > 1.0:
        print("warning: the camera is rolled over 1°; the ground geometry assumes a level camera: level the mount",
              file=log)
    args.out_file.parent.mkdir(parents=True, exist_ok=True)
    args.out_file.write_text(text)
    print(f"wrote {args.out_file}: camera.height_m {mount.height_m} m, camera.pitch_deg {mount.pitch_deg}; use it with "
          f"'croprow launch robot --params {args.out_file}' (or --ros-args --params-file {args.out_file})")
    return 0
