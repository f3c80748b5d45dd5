"""Perception node: camera image → U-Net + TSM → crop-row line, overlay and diagnostics.

A thin adapter: message conversion, parameters and a drop-oldest worker around CropRowDetector.
"""
from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import fields

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import CompressedImage, Image
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PolygonStamped

from croprow_msgs_py import diagnostics, names, qos
from croprow_msgs_py.image_conv import ImageConversionError, compressed_to_rgb, image_to_rgb, numpy_to_image
from croprow_msgs_py.latest import LatestSlot
from croprow_msgs_py.line_msg import CropRowLine
from croprow_msgs_py.node_main import StartupError, run_node
from croprow_msgs_py.params import Param, declare

from .detector import BadImageError, CropRowDetector
from .model_io import ModelLoadError
from .overlay import draw_overlay
from .tsm import TSMParams

PARAMS: dict[str, Param] = {
    "model_path": Param("", "U-Net checkpoint file; empty = the model shipped with croprow"),
    "device": Param("cpu", "torch device (cpu, cuda, cuda:1, …)"),
    "threads": Param(2, "torch CPU threads", 1, 256),
    "image_topic": Param(names.CAMERA_IMAGE, "colour camera topic (realsense2_camera default)"),
    "compressed": Param(False, "image_topic carries sensor_msgs/CompressedImage (jpeg/png)"),
    "line_topic": Param(names.LINE, "output: geometry_msgs/PolygonStamped crop-row line"),
    "publish_overlay": Param(False, "publish the debug overlay image (mask, ROI, line)"),
    "overlay_topic": Param(names.OVERLAY, "output: debug overlay, sensor_msgs/Image rgb8"),
    "diagnostics_period": Param(1.0, "seconds between /diagnostics messages", 0.05, 60.0),
    "fallback_warn_rate": Param(0.5, "warn in diagnostics when this share of frames used the preset anchor",
                                0.0, 1.0),
}
_TSM_DOCS = TSMParams.docs()
for _f in fields(TSMParams):
    PARAMS[f"tsm.{_f.name}"] = Param(_f.default, _TSM_DOCS[_f.name])


class PerceptionNode(Node):
    """Subscribes to the camera, publishes the central crop row of the newest frame."""

    def __init__(self) -> None:
        super().__init__(names.PERCEPTION_NODE)
        p = declare(self, PARAMS)
        try:
            tsm = TSMParams(**{f.name: p[f"tsm.{f.name}"] for f in fields(TSMParams)})
        except (TypeError, ValueError) as exc:
            raise StartupError(f"bad TSM parameters: {exc}") from None
        try:
            self.detector = CropRowDetector(p["model_path"] or None, p["device"], tsm, p["threads"])
        except ModelLoadError as exc:
            raise StartupError(str(exc)) from None
        self.params = p
        self.slot: LatestSlot = LatestSlot()
        self.line_pub = self.create_publisher(PolygonStamped, p["line_topic"], qos.RESULT)
        self.overlay_pub = self.create_publisher(Image, p["overlay_topic"], qos.CAMERA_PUB) \
            if p["publish_overlay"] else None
        self.diag_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, qos.RESULT)
        msg_type = CompressedImage if p["compressed"] else Image
        self.create_subscription(msg_type, p["image_topic"], self.slot.put, qos.CAMERA_SUB)
        self._stats = {"frames": 0, "bad": 0, "found": 0, "fallback": 0}
        self._latency: deque[float] = deque(maxlen=100)
        self._stamps: deque[float] = deque(maxlen=100)
        self._last_error = ""
        self.create_timer(p["diagnostics_period"], self._publish_diagnostics)
        self._worker = threading.Thread(target=self._work, name="croprow-perception", daemon=True)
        self._worker.start()
        self.get_logger().info(
            f"listening on {p['image_topic']} ({msg_type.__name__}), publishing {p['line_topic']}; "
            f"model input {self.detector.size} px, device {p['device']}")

    def _to_rgb(self, msg) -> np.ndarray:
        return compressed_to_rgb(msg) if isinstance(msg, CompressedImage) else image_to_rgb(msg)

    def _work(self) -> None:
        while not self.slot.closed:
            msg = self.slot.take(timeout=0.2)
            if msg is None:
                continue
            try:
                self._process(msg)
            except Exception:
                if not self.context.ok():  # SIGINT/SIGTERM shut rclpy down while a frame was in flight
                    return
                raise

    def _process(self, msg) -> None:
        """Detect the row in one camera message and publish line (and overlay)."""
        t0 = time.perf_counter()
        try:
            rgb = self._to_rgb(msg)
            det = self.detector.detect(rgb)
        except (ImageConversionError, BadImageError) as exc:
            self._stats["bad"] += 1
            self._last_error = str(exc)
            self.get_logger().warning(f"frame skipped: {exc}", throttle_duration_sec=2.0)
            return
        latency = (time.perf_counter() - t0) * 1000
        line = det.line
        out = CropRowLine(
            msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id or names.CAMERA_OPTICAL_FRAME,
            rgb.shape[1], rgb.shape[0], line is not None,
            *((line.lx1, line.lx2, line.confidence, line.anchor_fallback) if line else ()),
            latency_ms=latency,
        )
        self.line_pub.publish(out.to_msg())
        self._stats["frames"] += 1
        self._stats["found"] += line is not None
        self._stats["fallback"] += bool(line and line.anchor_fallback)
        self._latency.append(latency)
        self._stamps.append(time.monotonic())
        if self.overlay_pub is not None:
            img = draw_overlay(rgb, det.prob, line, self.detector.tsm)
            self.overlay_pub.publish(numpy_to_image(img, "rgb8", msg.header.stamp, msg.header.frame_id))

    def _publish_diagnostics(self) -> None:
        s = self._stats
        now = time.monotonic()
        recent = [t for t in self._stamps if now - t < 2.0]
        fps = (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) > 1 and recent[-1] > recent[0] else 0.0
        fallback_rate = s["fallback"] / s["found"] if s["found"] else 0.0
        level, message = diagnostics.OK, "detecting"
        if not recent:
            level, message = diagnostics.WARN, "no camera frames in the last 2 s"
        elif fallback_rate > self.params["fallback_warn_rate"]:
            level, message = diagnostics.WARN, f"preset anchor used in {100 * fallback_rate:.0f} % of frames"
        values = {"fps": fps, "latency_ms_median": float(np.median(self._latency)) if self._latency else 0.0,
                  "frames": s["frames"], "rows_found": s["found"], "anchor_fallback_rate": fallback_rate,
                  "frames_dropped": self.slot.dropped, "bad_frames": s["bad"], "last_error": self._last_error}
        self.diag_pub.publish(diagnostics.status_array(self.get_clock().now().to_msg(), "croprow: perception",
                                                       names.PERCEPTION_NODE, level, message, values))

    def close(self) -> None:
        self.slot.close()
        self._worker.join(timeout=2.0)


def main(argv: list[str] | None = None) -> int:
    return run_node(PerceptionNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
