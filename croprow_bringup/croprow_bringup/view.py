"""``croprow view``: the live graph in the browser, as a Foxglove WebSocket server (foxglove-sdk).

A separate participant that only listens, so the graph runs the same with or without it: the
camera (JPEG, at most ``image_rate`` Hz, scaled to ``image_width``), perception's overlay, the row
line/curve/end as image annotations on the camera, the line record, cmd_vel, the mission state,
diagnostics, and a top-down scene in odom (robot, its path, the row perception sees, and in the
simulator the field's plants). Open https://app.foxglove.dev → "Open connection" →
ws://127.0.0.1:8765 and import ``docs/foxglove/croprow_layout.json``.

The conversions (``annotations``, ``top_down``, ``jpeg_view``) are plain functions; ``ViewNode`` is the glue.
"""
from __future__ import annotations

import json
import math
import time
from collections import deque
from dataclasses import dataclass
from functools import partial

import cv2
import numpy as np

from croprow_msgs_py import names
from croprow_msgs_py.errors import ConfigError, ImageConversionError
from croprow_msgs_py.line import CropRowLine
from croprow_msgs_py.mission_msg import MissionMessageError, decode_mission, mission_message_type

# Foxglove channel topics (what the layout file refers to)
CH_CAMERA = "/croprow/view/camera"  # foxglove.CompressedImage
CH_OVERLAY = "/croprow/view/overlay"  # foxglove.CompressedImage (perception's publish_overlay:=true)
CH_ANNOTATIONS = "/croprow/view/annotations"  # foxglove.ImageAnnotations on CH_CAMERA's pixels
CH_TOP_DOWN = "/croprow/view/top_down"  # foxglove.SceneUpdate in odom
CH_TF = "/croprow/view/tf"  # foxglove.FrameTransform odom → base_link
CH_LINE = names.LINE  # JSON: CropRowLine.record()
CH_CMD_VEL = names.CMD_VEL  # JSON: {"linear_x", "angular_z"}
CH_MISSION = names.MISSION  # JSON: the controller's mission record (mission_msg.MISSION_FIELDS)
CH_DIAGNOSTICS = names.DIAGNOSTICS  # JSON: {"status": [{name, level, message, values}]}
CHANNELS = (CH_CAMERA, CH_OVERLAY, CH_ANNOTATIONS, CH_TOP_DOWN, CH_TF, CH_LINE, CH_CMD_VEL, CH_MISSION,
            CH_DIAGNOSTICS)

FIELD_EVERY = 10  # scene updates (at 5 Hz) between two of the field's plants
PATH_POSES = 1500  # odometry poses kept for the path (50 s at 30 Hz)
HUSKY_SIZE = (0.99, 0.67, 0.39)  # m, Clearpath Husky A200 footprint and height


@dataclass(frozen=True)
class ViewSettings:
    host: str = "127.0.0.1"
    port: int = 8765
    camera_topic: str = names.CAMERA_IMAGE
    compressed: bool = False  # listen to <camera_topic>/compressed (passed through, no re-encoding)
    image_rate: float = 10.0  # Hz at most per image channel: encoding 1280x720 at 30 Hz would cost a core
    image_width: int = 640  # raw frames are scaled to this width before JPEG
    jpeg_quality: int = 75

    def __post_init__(self) -> None:
        if not (0 <= self.port <= 65535 and self.image_rate > 0 and 16 <= self.image_width <= 8192
                and 1 <= self.jpeg_quality <= 100):
            raise ConfigError("view: port 0..65535, image_rate > 0, image_width 16..8192, jpeg_quality 1..100")


def jpeg_view(rgb: np.ndarray, width: int, quality: int) -> tuple[bytes, float]:
    """(JPEG bytes, scale) of an RGB frame scaled down to ``width`` (never up)."""
    scale = min(1.0, width / rgb.shape[1])
    if scale < 1.0:
        rgb = cv2.resize(rgb, (width, max(1, round(rgb.shape[0] * scale))), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ImageConversionError("JPEG encoding for the view failed")
    return buf.tobytes(), scale


def _stamp(line_or_sec, nsec: int | None = None):
    from foxglove.messages import Timestamp

    if nsec is None:
        return Timestamp(line_or_sec.stamp_sec, line_or_sec.stamp_nanosec)
    return Timestamp(int(line_or_sec), int(nsec))


def annotations(line: CropRowLine, scale: float):
    """The line (blue), the ground curve (yellow) and a text of the errors, in the camera view's pixels
    (``scale`` = view width / camera width)."""
    from foxglove.messages import (
        Color,
        ImageAnnotations,
        Point2,
        PointsAnnotation,
        PointsAnnotationType,
        TextAnnotation,
    )

    t = _stamp(line)
    pts, texts = [], []
    if line.found:
        h = line.height - 1
        pts.append(PointsAnnotation(timestamp=t, type=PointsAnnotationType.LineStrip, thickness=3,
                                    points=[Point2(x=line.lx1 * scale, y=0.0), Point2(x=line.lx2 * scale, y=h * scale)],
                                    outline_color=Color(r=0.1, g=0.4, b=1.0, a=1.0)))
        if len(line.curve_px) >= 2:
            pts.append(PointsAnnotation(timestamp=t, type=PointsAnnotationType.LineStrip, thickness=3,
                                        points=[Point2(x=u * scale, y=v * scale) for u, v in line.curve_px],
                                        outline_color=Color(r=1.0, g=0.85, b=0.1, a=1.0)))
        text = f"Δθ {line.theta_deg:+.1f}°  offset {line.offset:+.3f}  conf {line.confidence:.2f}"
        if line.has_curve:
            text += f"  row {100 * line.row_offset_m:+.1f} cm, {math.degrees(line.row_heading_rad):+.1f}°"
        if line.has_row_end:
            text += f"  end in {line.row_end_m:.2f} m"
    else:
        text = "no row"
    texts.append(TextAnnotation(timestamp=t, position=Point2(x=8.0, y=20.0), text=text, font_size=16,
                                text_color=Color(r=1, g=1, b=1, a=1), background_color=Color(r=0, g=0, b=0, a=0.6)))
    return ImageAnnotations(points=pts, texts=texts)


def row_in_odom(line: CropRowLine, pose: tuple[float, float, float], length: float = 6.0) -> list[tuple[float, float]]:
    """The row perception fitted (``line.ground_points``, base_link) moved into odom by ``pose`` (x, y, yaw)."""
    x0, y0, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    return [(x0 + c * x - s * y, y0 + s * x + c * y) for x, y in line.ground_points(length)]


def top_down(pose: tuple[float, float, float] | None, path: list[tuple[float, float]],
             row: list[tuple[float, float]], plants: list[tuple[float, float, bool]], stamp):
    """The SceneUpdate of the top-down view in odom: robot box, its path, the seen row, the plants."""
    from foxglove.messages import (
        Color,
        CubePrimitive,
        LinePrimitive,
        Point3,
        Pose,
        Quaternion,
        SceneEntity,
        SceneUpdate,
        SpherePrimitive,
        Vector3,
    )

    def p3(x, y, z=0.0):
        return Point3(x=float(x), y=float(y), z=z)

    entities = []
    if pose is not None:
        x, y, yaw = pose
        box = Pose(position=Vector3(x=x, y=y, z=HUSKY_SIZE[2] / 2),
                   orientation=Quaternion(x=0, y=0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))
        entities.append(SceneEntity(timestamp=stamp, frame_id=names.ODOM_FRAME, id="robot", cubes=[CubePrimitive(
            pose=box, size=Vector3(x=HUSKY_SIZE[0], y=HUSKY_SIZE[1], z=HUSKY_SIZE[2]),
            color=Color(r=0.95, g=0.75, b=0.1, a=0.8))]))
    lines = []
    if len(path) >= 2:
        lines.append(LinePrimitive(thickness=0.04, points=[p3(x, y, 0.01) for x, y in path],
                                   color=Color(r=0.9, g=0.2, b=0.2, a=1)))
    if len(row) >= 2:
        lines.append(LinePrimitive(thickness=0.06, points=[p3(x, y, 0.02) for x, y in row],
                                   color=Color(r=0.1, g=0.5, b=1.0, a=1)))
    entities.append(SceneEntity(timestamp=stamp, frame_id=names.ODOM_FRAME, id="paths", lines=lines))
    if plants:
        spheres = [SpherePrimitive(pose=Pose(position=Vector3(x=x, y=y, z=0.03), orientation=Quaternion(w=1.0)),
                                   size=Vector3(x=0.08, y=0.08, z=0.08),
                                   color=Color(r=0.6, g=0.4, b=0.1, a=1) if weed else Color(r=0.2, g=0.8, b=0.2, a=1))
                   for x, y, weed in plants]
        entities.append(SceneEntity(timestamp=stamp, frame_id=names.ODOM_FRAME, id="field", spheres=spheres))
    return SceneUpdate(entities=entities)


class ViewNode:
    """Subscribes the graph's topics and logs them to the Foxglove channels (construct after rclpy.init)."""

    def __init__(self, settings: ViewSettings) -> None:
        import foxglove
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from foxglove.channels import (
            CompressedImageChannel,
            FrameTransformChannel,
            ImageAnnotationsChannel,
            SceneUpdateChannel,
        )
        from geometry_msgs.msg import TwistStamped
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import CompressedImage, Image
        from visualization_msgs.msg import MarkerArray

        from croprow_msgs_py import qos
        from croprow_msgs_py.line_msg import line_message_type

        self.s = settings
        self.node = rclpy.create_node("croprow_view")
        try:
            self.server = foxglove.start_server(name="croprow", host=settings.host, port=settings.port)
        except Exception as exc:  # noqa: BLE001 — the SDK raises its own error types for a busy port
            self.node.destroy_node()
            raise ConfigError(f"view: cannot serve on {settings.host}:{settings.port}: {exc}") from None
        self.camera = CompressedImageChannel(CH_CAMERA)
        self.overlay = CompressedImageChannel(CH_OVERLAY)
        self.annotations = ImageAnnotationsChannel(CH_ANNOTATIONS)
        self.scene = SceneUpdateChannel(CH_TOP_DOWN)
        self.tf = FrameTransformChannel(CH_TF)
        self.json = {t: foxglove.Channel(t, message_encoding="json") for t in (CH_LINE, CH_CMD_VEL, CH_MISSION,
                                                                                 CH_DIAGNOSTICS)}
        self._scale = 1.0  # camera view px per camera px
        self._last_image = {CH_CAMERA: 0.0, CH_OVERLAY: 0.0}
        self._pose: tuple[float, float, float] | None = None
        self._path: deque[tuple[float, float]] = deque(maxlen=PATH_POSES)
        self._row: list[tuple[float, float]] = []
        self._plants: list[tuple[float, float, bool]] = []
        camera_type = CompressedImage if settings.compressed else Image
        n = self.node
        # images arrive serialized and only the ones shown are deserialized: a 1280x720 rgb8 frame
        # at 30 Hz would otherwise cost the view a conversion it throws away two times in three
        n.create_subscription(camera_type, names.transport_topic(settings.camera_topic, settings.compressed),
                              partial(self._on_image, CH_CAMERA, camera_type), qos.CAMERA_SUB, raw=True)
        n.create_subscription(Image, names.OVERLAY, partial(self._on_image, CH_OVERLAY, Image), qos.CAMERA_SUB,
                              raw=True)
        n.create_subscription(line_message_type(), names.LINE, self._on_line, qos.RESULT)
        n.create_subscription(TwistStamped, names.CMD_VEL, self._on_cmd, qos.CMD_VEL)
        n.create_subscription(mission_message_type(), names.MISSION, self._on_mission, qos.LATCHED)
        n.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self._on_diagnostics, qos.RESULT)
        n.create_subscription(Odometry, names.ODOM, self._on_odom, qos.RESULT)
        n.create_subscription(MarkerArray, names.SIM_FIELD, self._on_field, qos.LATCHED)
        n.create_timer(0.2, self._publish_scene)
        self._scene_ticks = 0
        n.get_logger().info(f"Foxglove WebSocket on ws://{settings.host}:{self.server.port} "
                            f"(camera {names.transport_topic(settings.camera_topic, settings.compressed)})")

    @property
    def port(self) -> int:
        return self.server.port

    def _due(self, channel: str) -> bool:
        now = time.monotonic()
        if now - self._last_image[channel] < 1.0 / self.s.image_rate:
            return False
        self._last_image[channel] = now
        return True

    def _on_image(self, channel: str, msg_type, data: bytes) -> None:
        """A serialized camera or overlay frame: deserialized, scaled and JPEG-encoded only when due
        (a JPEG camera stream is passed through as it is)."""
        from foxglove.messages import CompressedImage as FgImage
        from rclpy.serialization import deserialize_message

        from croprow_msgs_py.image_conv import image_to_rgb

        if not self._due(channel):
            return
        try:
            msg = deserialize_message(data, msg_type)
            if hasattr(msg, "format"):  # CompressedImage
                jpeg, scale = bytes(msg.data), 1.0
            else:
                jpeg, scale = jpeg_view(image_to_rgb(msg), self.s.image_width, self.s.jpeg_quality)
        except (ImageConversionError, RuntimeError, ValueError) as exc:  # rclpy: RuntimeError for bad CDR
            self.node.get_logger().warning(f"{channel} frame not shown: {exc}", throttle_duration_sec=5.0)
            return
        (self.camera if channel == CH_CAMERA else self.overlay).log(FgImage(
            timestamp=_stamp(msg.header.stamp.sec, msg.header.stamp.nanosec), frame_id=msg.header.frame_id,
            data=jpeg, format="jpeg"))
        if channel == CH_CAMERA:
            self._scale = scale

    def _on_line(self, msg) -> None:
        from croprow_msgs_py.line_msg import LineMessageError, decode_line

        try:
            line = decode_line(msg)
        except LineMessageError as exc:
            self.node.get_logger().warning(f"line not shown: {exc}", throttle_duration_sec=5.0)
            return
        self.json[CH_LINE].log(line.record())
        self.annotations.log(annotations(line, self._scale))
        if self._pose is not None and line.has_curve:
            self._row = row_in_odom(line, self._pose)

    def _on_cmd(self, msg) -> None:
        self.json[CH_CMD_VEL].log({"linear_x": msg.twist.linear.x, "angular_z": msg.twist.angular.z})

    def _on_mission(self, msg) -> None:
        try:
            self.json[CH_MISSION].log(decode_mission(msg))
        except MissionMessageError as exc:
            self.node.get_logger().warning(f"mission not shown: {exc}", throttle_duration_sec=5.0)

    def _on_diagnostics(self, msg) -> None:
        self.json[CH_DIAGNOSTICS].log({"status": [
            {"name": st.name, "level": int.from_bytes(st.level, "little") if isinstance(st.level, bytes)
             else int(st.level), "message": st.message, "values": {kv.key: kv.value for kv in st.values}}
            for st in msg.status]})

    def _on_odom(self, msg) -> None:
        from foxglove.messages import FrameTransform, Quaternion, Vector3

        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
        if not all(math.isfinite(v) for v in (p.x, p.y, yaw)):
            return
        self._pose = (p.x, p.y, yaw)
        if not self._path or math.hypot(p.x - self._path[-1][0], p.y - self._path[-1][1]) > 0.02:
            self._path.append((p.x, p.y))
        self.tf.log(FrameTransform(timestamp=_stamp(msg.header.stamp.sec, msg.header.stamp.nanosec),
                                   parent_frame_id=names.ODOM_FRAME, child_frame_id=names.BASE_FRAME,
                                   translation=Vector3(x=p.x, y=p.y, z=0.0),
                                   rotation=Quaternion(x=q.x, y=q.y, z=q.z, w=q.w)))

    def _on_field(self, msg) -> None:
        self._plants = [(pt.x, pt.y, m.ns == "weeds") for m in msg.markers for pt in m.points]

    def _publish_scene(self) -> None:
        """Robot, path and row at 5 Hz; the plants (≈ 250 KB for the default field) every 2 s only:
        scene entities stay in the viewer until replaced."""
        now = self.node.get_clock().now().to_msg()
        plants = self._plants if self._scene_ticks % FIELD_EVERY == 0 else []
        self._scene_ticks += 1
        self.scene.log(top_down(self._pose, list(self._path), self._row, plants, _stamp(now.sec, now.nanosec)))

    def close(self) -> None:
        self.server.stop()
        self.node.destroy_node()


def serve(settings: ViewSettings, duration: float | None = None, ros_args: list[str] | None = None) -> int:
    """Run the view until Ctrl-C/SIGTERM (or ``duration`` s); ``ros_args`` as after --ros-args."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=["croprow_view", "--ros-args", *ros_args] if ros_args else None)
    view = None
    try:
        view = ViewNode(settings)
        end = None if duration is None else time.monotonic() + duration
        while rclpy.ok() and (end is None or time.monotonic() < end):
            rclpy.spin_once(view.node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if view is not None:
            view.close()
        rclpy.try_shutdown()
    return 0


def layout_json() -> str:
    """The Foxglove layout (docs/foxglove/croprow_layout.json) over the view's channels: camera with
    the line annotations, overlay, top-down scene, row errors and cmd_vel plots, mission, diagnostics."""
    import foxglove.layouts as fl

    def image(topic: str, title: str, with_annotations: bool):
        ann = {CH_ANNOTATIONS: fl.ImageAnnotationSettings(visible=True)} if with_annotations else None
        return fl.ImagePanel(title=title, config=fl.ImageConfig(image_mode=fl.ImageModeConfig(
            image_topic=topic, annotations=ann)))

    def plot(title: str, paths: list[str]):
        return fl.PlotPanel(title=title, config=fl.PlotConfig(paths=[fl.PlotSeries(value=p) for p in paths],
                                                              show_legend=True))

    def split(direction: str, *items):
        return fl.SplitContainer(direction=direction, items=[fl.SplitItem(proportion=1, content=c) for c in items])

    top_down = fl.ThreeDeePanel(title="top-down (odom)", config=fl.ThreeDeeConfig(
        follow_tf=names.BASE_FRAME, follow_mode="follow-position",
        camera_state=fl.ThreeDeeCameraState(distance=14.0, perspective=False, phi=0.0),
        topics={CH_TOP_DOWN: fl.BaseRendererSceneUpdateTopicSettings(visible=True)}))
    layout = fl.Layout(content=split(
        "row",
        split("column", image(CH_CAMERA, "camera + row", True), image(CH_OVERLAY, "perception overlay", False)),
        split("column", top_down,
              plot("row errors", [f"{CH_LINE}.row_offset_m", f"{CH_LINE}.row_heading_deg", f"{CH_LINE}.confidence"]),
              plot("cmd_vel", [f"{CH_CMD_VEL}.linear_x", f"{CH_CMD_VEL}.angular_z"])),
        split("column", fl.RawMessagesPanel(title="mission", config=fl.RawMessagesConfig(topic_path=CH_MISSION)),
              fl.RawMessagesPanel(title="diagnostics", config=fl.RawMessagesConfig(topic_path=CH_DIAGNOSTICS)),
              fl.RawMessagesPanel(title="line", config=fl.RawMessagesConfig(topic_path=CH_LINE)))))
    return json.dumps(json.loads(layout.to_json()), indent=1) + "\n"


def layout_topics(layout: dict) -> set[str]:
    """Every channel topic a layout refers to (image, annotation and 3D topics, message paths)."""
    found: set[str] = set()

    def walk(node, key: str = "") -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                if k in ("annotations", "topics") and isinstance(v, dict):
                    found.update(t for t in v if t.startswith("/"))
                walk(v, k)
        elif isinstance(node, list):
            for v in node:
                walk(v, key)
        elif isinstance(node, str) and node.startswith("/") and key in ("imageTopic", "topicPath", "value"):
            found.add(node.split(".")[0])

    walk(layout)
    return found
