"""Perception node: camera image → U-Net + TSM → crop-row line, overlay and diagnostics.

A thin adapter: message conversion, parameters and two drop-oldest worker stages (decoding; the
network and what follows) around CropRowDetector.

A managed (lifecycle) node: configure loads the network and creates the topics and the worker stages,
activate lets camera frames in and lines out, deactivate stops them, cleanup frees it all. With
``managed`` false (the default) it configures and activates itself at start.
"""
from __future__ import annotations

import math
import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass
from typing import ClassVar

import cv2
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.lifecycle import LifecycleNode
from sensor_msgs.msg import CameraInfo, CompressedImage, Image

from croprow_msgs_py import diagnostics, names, qos
from croprow_msgs_py.config import setting
from croprow_msgs_py.image_conv import (
    ImageConversionError,
    compressed_to_rgb,
    compressed_to_rgb_scaled,
    image_to_rgb,
    numpy_to_image,
)
from croprow_msgs_py.line_msg import LINE_TYPE, encode_line, line_message_type
from croprow_msgs_py.node_main import ManagedSteps, StartupError, bring_up, run_node
from croprow_msgs_py.params import ParameterHandler

from ..detector import BadImageError, CropRowDetector, DetectorConfig, NetworkParams, colour_notes
from ..ground.curve import CurveParams
from ..ground.ground import GroundCamera, MountParams
from ..rowline.overlay import draw_detection
from ..rowline.row_end import RowEndParams
from ..rowline.stream import RowStream
from ..rowline.tracking import TrackParams, Verdict
from ..rowline.tsm import TSMParams, WindowParams
from ..segmentation.colour import ColourParams
from ..segmentation.model_io import ModelLoadError
from .latest import LatestSlot

COLOURLESS_MESSAGE = ("camera frames carry no colour (a mono stream or a grey image): the network finds rows by "
                      "their colour and reports none, so the robot stays stopped — publish the colour stream")


@dataclass(frozen=True)
class PerceptionSettings:
    """The node's own parameters (the Triangle Scan's are TSMParams, as ``tsm.*``)."""

    # earlier names of fields: a value given by one is refused, naming the field's name now
    RENAMED: ClassVar[dict[str, str]] = {"diagnostics_period": "diagnostics_period_s"}
    model_path: str = setting("", "U-Net checkpoint file; empty = the model shipped with croprow", live=False)
    device: str = setting("cpu", "torch device (cpu, cuda, cuda:1, …)", live=False)
    threads: int = setting(2, "torch CPU threads", 1, 256, live=False)
    adaptive_threads: bool = setting(True, "run the network on one thread instead of <threads> while one is faster "
                                           "(a busy machine), trying the other count now and then", live=False)
    image_topic: str = setting(names.CAMERA_IMAGE, "colour camera topic (realsense2_camera default)", live=False)
    camera_info_topic: str = setting(names.CAMERA_INFO, "intrinsics for the ground geometry (else camera.*fov)",
                                     live=False)
    odom_topic: str = setting(names.ODOM, "nav_msgs/Odometry that moves remembered row points (curve.memory_m); "
                                          "Clearpath Jazzy: /<namespace>/platform/odom (wheels) or "
                                          "/<namespace>/platform/odom/filtered (EKF)", live=False)
    compressed: bool = setting(False, "subscribe sensor_msgs/CompressedImage (jpeg/png) on <image_topic>/compressed, "
                                      "as image_transport names it", live=False)
    reduced_decode: bool = setting(True, "decode JPEG at the smallest 1/2, 1/4, 1/8 scale the network's input "
                                         "allows (the line stays in the camera's pixels)")
    line_topic: str = setting(names.LINE, f"output: {LINE_TYPE} crop-row line", live=False)
    publish_overlay: bool = setting(False, "publish the debug overlay image (mask, ROI, line)", live=False)
    overlay_topic: str = setting(names.OVERLAY, "output: debug overlay, sensor_msgs/Image rgb8", live=False)
    diagnostics_period_s: float = setting(1.0, "seconds between /diagnostics messages", 0.05, 60.0, live=False)
    fallback_warn_rate: float = setting(
        0.5, "warn in diagnostics when this share of frames used the preset anchor", 0.0, 1.0)
    managed: bool = setting(False, "wait unconfigured for a lifecycle manager (lifecycle_msgs ChangeState on "
                                   "~/change_state); false: configure and activate at start", live=False)

    def __post_init__(self) -> None:
        if not (self.threads >= 1 and 0.05 <= self.diagnostics_period_s <= 60 and 0 <= self.fallback_warn_rate <= 1):
            raise ValueError("threads >= 1, diagnostics_period_s within 0.05..60 s and fallback_warn_rate within 0..1")


@dataclass(frozen=True)
class _Prepared:
    """A decoded camera frame on its way from the decoding stage to the network."""

    header: object  # std_msgs/Header of the camera message
    rgb: np.ndarray  # as decoded (for the overlay)
    size: tuple[int, int]  # the camera frame's (width, height): the line is in its pixels
    x: object  # the network's input (torch tensor)
    t0: float  # perf_counter when decoding began


POSE_MATCH_S = 0.2  # an odometry pose this close to the image stamp is the robot's pose for that frame


class PerceptionNode(ManagedSteps, LifecycleNode):
    """Subscribes to the camera, publishes the central crop row of the newest frame."""

    def __init__(self) -> None:
        super().__init__(names.PERCEPTION_NODE)
        self.params = ParameterHandler(self, {"node": (PerceptionSettings, ""), "tsm": (TSMParams, "tsm."),
                                              "curve": (CurveParams, "curve."), "camera": (MountParams, "camera."),
                                              "window": (WindowParams, "window."),
                                              "row_end": (RowEndParams, "row_end."),
                                              "track": (TrackParams, "track."),
                                              "colour": (ColourParams, "colour."),
                                              "network": (NetworkParams, "network.")},
                                       self._on_params)
        self.active = False  # lifecycle state active: frames in, lines out
        self.detector = None  # the network, topics and worker stages exist between configure and cleanup
        self._entities: list = []
        self._stages: list[threading.Thread] = []
        if not self.params["node"].managed:
            bring_up(self)

    def _configure(self) -> None:
        s: PerceptionSettings = self.params["node"]
        try:
            self.detector = CropRowDetector(DetectorConfig(
                model_path=s.model_path or None, device=s.device, threads=s.threads,
                adaptive_threads=s.adaptive_threads, tsm=self.params["tsm"], curve=self.params["curve"],
                mount=self.params["camera"], row_end=self.params["row_end"], colour=self.params["colour"],
                network=self.params["network"]))
        except ModelLoadError as exc:
            raise StartupError(str(exc)) from None
        self.slot: LatestSlot = LatestSlot()
        self.line_pub = self.create_publisher(line_message_type(), s.line_topic, qos.RESULT)
        self.overlay_pub = self.create_publisher(Image, s.overlay_topic, qos.CAMERA_PUB) if s.publish_overlay else None
        self.diag_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, qos.RESULT)
        msg_type = CompressedImage if s.compressed else Image
        self.image_topic = names.transport_topic(s.image_topic, s.compressed)
        self._entities = [self.line_pub, self.diag_pub, *([self.overlay_pub] if self.overlay_pub else []),
                          self.create_subscription(msg_type, self.image_topic, self._on_image, qos.CAMERA_SUB),
                          self.create_subscription(CameraInfo, s.camera_info_topic, self._on_camera_info,
                                                   qos.CAMERA_SUB),
                          self.create_subscription(Odometry, s.odom_topic, self._on_odom, qos.RESULT)]
        self.stream = RowStream(self.detector, self.params["curve"], self.params["window"], self.params["track"])
        self.memory, self.window, self.tracker = self.stream.memory, self.stream.window, self.stream.tracker
        self._poses: deque[tuple[float, float, float, float, float]] = deque(maxlen=90)  # stamp, x, y, yaw, odometer
        self._poses_lock = threading.Lock()
        self._stats = {"frames": 0, "bad": 0, "found": 0, "fallback": 0, "errors": 0, "colourless": 0, "pale": 0,
                       "blue": 0, "mirrored": 0}
        self._colourless: deque[bool] = deque(maxlen=30)  # the last decoded frames: grey or not
        self._latency: deque[float] = deque(maxlen=100)
        self._stamps: deque[float] = deque(maxlen=100)
        self._last_error = ""
        self._last_error_time = -1e9
        self._entities.append(self.create_timer(s.diagnostics_period_s, self._publish_diagnostics))
        # two stages, each on its own thread and each keeping only the newest item: decoding the next
        # frame (JPEG, resize, normalise: ≈ 16 of ≈ 50 ms of CPU a frame here) runs beside the network
        # on the last one, on a core the network leaves (1280x720 JPEG from an outside driver at 30 Hz:
        # 54–60 % → 68–73 % of frames answered on the project's 2-core VM on its slower Xeon host)
        self.ready: LatestSlot[_Prepared] = LatestSlot()
        self._busy_since: float | None = None  # monotonic time the network stage began its frame
        self._stage_s = {"prepare": 0.0, "process": 0.0}  # running means of each stage's duration
        self._stages = [threading.Thread(target=self._run_stage, args=(self.slot, self._prepare, self._decode_due),
                                         name="croprow-decode", daemon=True),
                        threading.Thread(target=self._run_stage, args=(self.ready, self._process),
                                         name="croprow-perception", daemon=True)]
        for t in self._stages:
            t.start()
        self.get_logger().info(
            f"listening on {self.image_topic} ({msg_type.__name__}), publishing {s.line_topic}; "
            f"model input {self.detector.size[0]}x{self.detector.size[1]} px, device {s.device}")

    def _activate(self) -> None:
        self.active = True
        self.get_logger().info("active")

    def _deactivate(self) -> None:
        self.active = False  # a frame in the network now is dropped before its line is published
        self.slot.take(timeout=0)  # the frames waiting go unread
        self.ready.take(timeout=0)
        self.get_logger().info("inactive: no frames taken, no lines published")

    def _drop(self) -> None:
        """Stop the worker stages, destroy the topics and timer of ``_configure``, free the network."""
        self.active = False
        self.close()
        self.destroy_entities(self._entities)
        self._entities, self._stages, self.detector = [], [], None

    def _on_image(self, msg) -> None:
        if self.active:
            self.slot.put(msg)

    def _on_params(self, group: str, value) -> None:
        # each is read once per frame by the worker; unconfigured, configure reads them
        if self.detector is None:
            return
        if group == "tsm":
            self.detector.tsm = value
        elif group == "curve":
            self.detector.curve = value
            self.memory.travel = value.memory_m
        elif group == "window":
            self.window.p = value
            self.window.reset()
        elif group == "row_end":
            self.detector.row_end = value
        elif group == "colour":
            self.detector.colour = value
        elif group == "network":
            self.detector.network = value
        elif group == "track":
            self.tracker.p = value
            self.tracker.reset()
        elif group == "camera":
            self.detector.mount = value
            self.detector.camera = None  # rebuilt from the next CameraInfo with the new mount

    def _on_odom(self, msg: Odometry) -> None:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        with self._poses_lock:
            odo = 0.0
            if self._poses:
                last = self._poses[-1]
                odo = last[4] + math.hypot(p.x - last[1], p.y - last[2])
            self._poses.append((stamp, p.x, p.y, yaw, odo))

    def _pose_at(self, stamp: float) -> tuple[float, float, float, float] | None:
        """Odometry pose (x, y, yaw, odometer) nearest the image stamp, if one is within POSE_MATCH_S."""
        with self._poses_lock:
            poses = list(self._poses)
        if not poses:
            return None
        best = min(poses, key=lambda p: abs(p[0] - stamp))
        return best[1:] if abs(best[0] - stamp) <= POSE_MATCH_S else None

    def _on_camera_info(self, msg: CameraInfo) -> None:
        cam = self.detector.camera
        if cam is not None and (cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy) == (
                msg.width, msg.height, msg.k[0], msg.k[4], msg.k[2], msg.k[5]):
            return
        try:
            if msg.width < 1 or msg.height < 1:
                raise ValueError(f"image size {msg.width}x{msg.height}")
            self.detector.camera = GroundCamera.from_k(msg.width, msg.height, msg.k, self.detector.mount)
        except ValueError as exc:
            self.get_logger().warning(f"camera_info ignored (field-of-view intrinsics stay): {exc}",
                                      throttle_duration_sec=10.0)
            return
        self.get_logger().info(f"ground geometry from camera_info: {msg.width}x{msg.height}, "
                               f"fx {msg.k[0]:.1f}, fy {msg.k[4]:.1f}")

    def _run_stage(self, slot: LatestSlot, step, due=None) -> None:
        """Hand the newest item of ``slot`` to ``step`` until the slot closes (each time ``due()`` says
        so, when given)."""
        while not slot.closed:
            if due is not None and not due():
                continue
            item = slot.take(timeout=0.2)
            if item is None:
                continue
            try:
                step(item)
            except Exception as exc:  # noqa: BLE001 — one broken frame must not end perception
                if not self.context.ok():  # SIGINT/SIGTERM shut rclpy down while a frame was in flight
                    return
                self._on_worker_error(exc)

    def _on_worker_error(self, exc: Exception) -> None:
        """Log an unexpected error with its traceback (throttled), count it, go on with the next frame."""
        self._stats["errors"] += 1
        self._last_error = f"{exc.__class__.__name__}: {exc}"
        self._last_error_time = time.monotonic()
        self.get_logger().error(f"frame failed ({self._stats['errors']} so far), going on with the next: "
                                f"{''.join(traceback.format_exception(exc)).rstrip()}", throttle_duration_sec=5.0)

    def _decode(self, msg) -> tuple[np.ndarray, tuple[int, int] | None]:
        """RGB of a camera message and the camera frame's size when it was decoded smaller: a JPEG is
        decoded at the scale the network needs (1280x720 → 640x360 for 256 px: 17 → 12 ms busy)."""
        if not isinstance(msg, CompressedImage):
            return image_to_rgb(msg), None
        if not self.params["node"].reduced_decode:
            return compressed_to_rgb(msg), None
        return compressed_to_rgb_scaled(msg, self.detector.size)

    def _decode_due(self) -> bool:
        """Whether the decoding stage takes the next camera frame now: once the network has taken the
        last decoded one (else a third of the frames were decoded for nothing at 30 Hz here), and
        so late that the decoding ends about when the network is free — with the newest frame then
        (half a decoding early: a network that never waits over a fresher frame; starting exactly on
        time answered 5–10 points fewer frames for 10–20 ms less latency)."""
        if not self.ready.wait_empty(timeout=0.2):
            return False
        since, stage = self._busy_since, self._stage_s
        if since is not None:
            lead = since + stage["process"] - 1.5 * stage["prepare"] - time.monotonic()
            if lead > 0:
                time.sleep(min(lead, 0.2))
        return True

    def _timed(self, stage: str, t0: float) -> None:
        """Fold the duration of a stage that began at monotonic ``t0`` into its running mean."""
        dt = time.monotonic() - t0
        old = self._stage_s[stage]
        self._stage_s[stage] = dt if old == 0.0 else 0.8 * old + 0.2 * dt

    def _prepare(self, msg) -> None:
        """Stage 1: decode one camera message and make the network's input; a bad frame is counted
        and skipped here."""
        t0, began = time.perf_counter(), time.monotonic()
        try:
            rgb, size = self._decode(msg)
            x = self.detector.prepare(rgb)
        except (ImageConversionError, BadImageError) as exc:
            self._stats["bad"] += 1
            self._last_error = str(exc)
            self.get_logger().warning(f"frame skipped: {exc}", throttle_duration_sec=2.0)
            return
        self._timed("prepare", began)
        notes = colour_notes(self.detector, rgb)
        self._colourless.append("colourless" in notes)
        if "colourless" in notes:
            self._stats["colourless"] += 1
            self.get_logger().warning(COLOURLESS_MESSAGE, throttle_duration_sec=10.0)
        elif "colour_gain" in notes:  # paler than the network's training frames: its colour scaled up
            self._stats["pale"] += 1
        self._stats["blue"] += "blue_gain" in notes  # less blue than CRDLD's frames, colour.blue_floor set
        self.ready.put(_Prepared(msg.header, rgb, size or (rgb.shape[1], rgb.shape[0]), x, t0))

    def _process(self, frame: _Prepared) -> None:
        """Stage 2: detect the row in a prepared frame and publish line (and overlay)."""
        self._busy_since = time.monotonic()
        try:
            self._publish_detection(frame)
        finally:
            self._timed("process", self._busy_since)
            self._busy_since = None

    def _publish_detection(self, frame: _Prepared) -> None:
        header, rgb = frame.header, frame.rgb
        pose = self._pose_at(header.stamp.sec + header.stamp.nanosec * 1e-9)
        stamp = header.stamp
        det, line, verdict = self.stream.step(frame.x, frame.size, pose, stamp.sec, stamp.nanosec,
                                              header.frame_id or names.CAMERA_OPTICAL_FRAME, frame.t0)
        if not self.active:
            return
        self.line_pub.publish(encode_line(line))
        self._stats["frames"] += 1
        self._stats["found"] += det.line is not None
        self._stats["fallback"] += bool(det.line and det.line.anchor_fallback)
        self._stats["mirrored"] += det.mirrored  # network.flip_*: the frame went through the network twice
        self._latency.append(det.latency_ms)
        self._stamps.append(time.monotonic())
        if self.overlay_pub is not None:
            if (rgb.shape[1], rgb.shape[0]) != (det.width, det.height):
                rgb = cv2.resize(rgb, (det.width, det.height), interpolation=cv2.INTER_LINEAR)
            img = draw_detection(rgb, det, self.detector.tsm)
            self.overlay_pub.publish(numpy_to_image(img, "rgb8", stamp, header.frame_id))

    def _publish_diagnostics(self) -> None:
        self.diag_pub.publish(self.diagnostics())

    def diagnostics(self) -> DiagnosticArray:
        """The node's status now, as its timer publishes it on /diagnostics (level, message and values)."""
        s = self._stats
        now = time.monotonic()
        recent = [t for t in self._stamps if now - t < 2.0]
        fps = (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) > 1 and recent[-1] > recent[0] else 0.0
        fallback_rate = s["fallback"] / s["found"] if s["found"] else 0.0
        level, message = diagnostics.OK, "detecting"
        grey = list(self._colourless)
        if not self.active:
            level, message = diagnostics.OK, "inactive (lifecycle): no frames taken"
        elif not recent:
            level, message = diagnostics.WARN, "no camera frames in the last 2 s"
        elif grey and sum(grey) > len(grey) / 2:
            level, message = diagnostics.WARN, COLOURLESS_MESSAGE
        elif fallback_rate > self.params["node"].fallback_warn_rate:
            level, message = diagnostics.WARN, f"preset anchor used in {100 * fallback_rate:.0f} % of frames"
        if now - self._last_error_time < 10.0:
            level, message = diagnostics.ERROR, f"{s['errors']} frames failed: {self._last_error}"
        values = {"fps": fps, "latency_ms_median": float(np.median(self._latency)) if self._latency else 0.0,
                  "frames": s["frames"], "rows_found": s["found"], "anchor_fallback_rate": fallback_rate,
                  "frames_dropped": self.slot.dropped + self.ready.dropped, "bad_frames": s["bad"],
                  "failed_frames": s["errors"], "colourless_frames": s["colourless"], "pale_frames": s["pale"],
                  "blue_frames": s["blue"],
                  "gated_frames": self.tracker.counts[Verdict.GATED],
                  "pending_frames": self.tracker.counts[Verdict.PENDING],
                  "track_resets": self.tracker.counts[Verdict.RESET],
                  "network_threads": self._network_threads(),
                  "flip_average": self.detector.network.flip_average,
                  "flip_below": self.detector.network.flip_below, "mirrored_frames": s["mirrored"],
                  "last_error": self._last_error}
        return diagnostics.status_array(self.get_clock().now().to_msg(), "croprow: perception",
                                        names.PERCEPTION_NODE, level, message, values)

    def _network_threads(self) -> int:
        """The CPU threads the network runs on now (``adaptive_threads``: one, or ``threads``)."""
        chooser = self.detector.thread_chooser
        return chooser.threads() if chooser is not None else self.params["node"].threads

    def frame_counts(self) -> dict[str, int]:
        """What became of the camera frames since configure: received, lines published, dropped for
        newer frames (drop-oldest stages), bad (not decodable) and failed (an error in the network or
        after it)."""
        s = self._stats
        return {"received": self.slot.received, "published": s["frames"],
                "dropped": self.slot.dropped + self.ready.dropped, "bad": s["bad"], "failed": s["errors"]}

    @property
    def last_error(self) -> str:
        """The reason the last bad or failed frame was refused ("" while none was)."""
        return self._last_error

    def workers_alive(self) -> bool:
        """Whether both worker stages (decoding; the network and what follows) run."""
        return bool(self._stages) and all(t.is_alive() for t in self._stages)

    def frame_summary(self) -> str:
        """``frame_counts`` in one line (logged at shutdown: a bag replay's user sees how many of its
        frames were answered)."""
        c = self.frame_counts()
        return (f"{c['received']} camera frames: {c['published']} lines published, {c['dropped']} dropped "
                f"for newer frames, {c['bad']} bad, {c['failed']} failed")

    def before_shutdown(self, why: str) -> None:
        if self.detector is not None:
            self.get_logger().info(f"{why}: {self.frame_summary()}")

    def close(self) -> None:
        if not self._stages:
            return
        self.slot.close()
        self.ready.close()
        for t in self._stages:
            t.join(timeout=2.0)


def main(argv: list[str] | None = None) -> int:
    return run_node(PerceptionNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
