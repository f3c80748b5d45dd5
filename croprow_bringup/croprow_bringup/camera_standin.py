"""A stand-in for an outside camera driver (realsense2_camera): its own process, its own DDS settings.

``python -m croprow_bringup.camera_standin --width 1280 --height 720 --rate 30 --duration 10``
publishes field frames the way a driver does — each frame stamped when it is taken, rgb8 on the
image topic or JPEG (encoded per frame, in this process, as image_transport's compressed plugin
does) on ``<topic>/compressed`` — and prints one JSON line with what it sent. ``croprow bench graph
--publisher outside`` starts it with the environment stripped of croprow's DDS settings (stock
FastDDS, as on a robot where nobody configured the driver).
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from croprow_bringup.dds import CROPROW_DDS_VARIABLES
from croprow_msgs_py import names
from croprow_msgs_py.errors import GraphError
from croprow_perception.evaluation.synthetic import field_image

JPEG_QUALITY = 80  # at 95 a synthetic 1280x720 frame is 640 KB, over stock FastDDS's 512 KB segment


def stock_environment(env: dict) -> dict:
    """``env`` without croprow's DDS settings: what a driver started by someone else runs with."""
    return {k: v for k, v in env.items() if k not in CROPROW_DDS_VARIABLES}


def camera_qos(reliable: bool):
    """A driver's image QoS: realsense2_camera 4.x offers SYSTEM_DEFAULT (reliable) by default;
    many drivers (and ``image_qos:=SENSOR_DATA``) publish best effort, depth 5."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=5, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT)


class Frames:
    """Frames of a moving camera (the image drifts sideways a little, so no two are equal)."""

    def __init__(self, width: int, height: int, encoding: str, quality: int = JPEG_QUALITY) -> None:
        self.encoding = encoding
        self.quality = quality
        base = field_image(width + 32, height, seed=1)
        self.views = [np.ascontiguousarray(base[:, s:s + width]) for s in range(0, 32, 4)]

    def message(self, i: int, stamp, frame_id: str):
        from croprow_msgs_py.image_conv import numpy_to_image, rgb_to_compressed

        rgb = self.views[i % len(self.views)]
        if self.encoding == "jpeg":
            return rgb_to_compressed(rgb, "jpeg", self.quality, stamp, frame_id)
        return numpy_to_image(rgb, "rgb8", stamp, frame_id)


def publish(args: argparse.Namespace) -> dict:
    """Wait for a subscriber, publish ``rate`` Hz for ``seconds``, return what was sent."""
    import rclpy
    from sensor_msgs.msg import CompressedImage, Image

    rclpy.init()
    node = rclpy.create_node("croprow_camera_standin")
    jpeg = args.encoding == "jpeg"
    topic = f"{args.topic}/compressed" if jpeg else args.topic
    pub = node.create_publisher(CompressedImage if jpeg else Image, topic, camera_qos(args.reliable))
    frames = Frames(args.width, args.height, args.encoding, args.jpeg_quality)
    end = time.monotonic() + args.wait
    while pub.get_subscription_count() == 0 and time.monotonic() < end:
        time.sleep(0.05)
    if pub.get_subscription_count() == 0:
        node.destroy_node()
        rclpy.shutdown()
        raise GraphError(f"nobody subscribed to {topic} within {args.wait:.0f} s")
    time.sleep(args.settle)
    sent, stamps, nbytes = 0, [], 0
    t0, cpu0 = time.perf_counter(), time.process_time()
    while time.perf_counter() - t0 < args.duration:
        stamp = node.get_clock().now().to_msg()
        msg = frames.message(sent, stamp, names.CAMERA_OPTICAL_FRAME)
        pub.publish(msg)
        nbytes += len(msg.data)
        stamps.append(stamp.sec + stamp.nanosec * 1e-9)
        sent += 1
        time.sleep(max(0.0, t0 + sent / args.rate - time.perf_counter()))
    elapsed, cpu = time.perf_counter() - t0, time.process_time() - cpu0  # the driver's own load (JPEG encoding)
    time.sleep(0.5)  # let the last frames leave before the participant goes
    node.destroy_node()
    rclpy.shutdown()
    return {"topic": topic, "frames_sent": sent, "seconds": elapsed, "first_stamp": stamps[0],
            "last_stamp": stamps[-1], "mean_bytes": nbytes / max(1, sent), "cpu_seconds": cpu}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="camera_standin", description=__doc__.splitlines()[0])
    p.add_argument("--topic", default=names.CAMERA_IMAGE, help="raw image topic; JPEG goes to <topic>/compressed")
    p.add_argument("--width", type=int, default=1280)
    p.add_argument("--height", type=int, default=720)
    p.add_argument("--rate", type=float, default=30.0, help="frames per second, Hz")
    p.add_argument("--duration", type=float, default=10.0, help="seconds of frames")
    p.add_argument("--encoding", choices=("rgb8", "jpeg"), default="rgb8")
    p.add_argument("--jpeg-quality", type=int, default=JPEG_QUALITY)
    p.add_argument("--reliable", action="store_true", help="reliable QoS (realsense default) instead of best effort")
    p.add_argument("--wait", type=float, default=60.0, help="seconds to wait for a subscriber")
    p.add_argument("--settle", type=float, default=1.0, help="seconds between the first match and the stream")
    return p


def main(argv: list[str] | None = None) -> int:
    try:
        result = publish(parser().parse_args(argv))
    except GraphError as exc:
        print(f"camera_standin: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
