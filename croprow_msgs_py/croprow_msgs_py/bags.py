"""rosbag2 files via the ``rosbags`` library: open and validate, info, the image topic, write."""
from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from rosbags.rosbag2 import CompressionFormat, CompressionMode, Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
# zstd as ros2 bag writes it: mcap compresses its chunks (the mcap plugin's default and its zstd presets),
# sqlite3 each message (--compression-mode message). rosbags reads lz4 mcap chunks too but cannot write them.
COMPRESSIONS = ("none", "zstd")
IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
IMAGE_TOPIC_RULE = ("the bag's only image topic, else its colour stream (a topic with /color/ in its name, as "
                    "realsense2_camera and Clearpath name it), its CompressedImage variant when the bag has one")
IMAGE_TOPIC_HELP = f"image topic to run on (default: {IMAGE_TOPIC_RULE})"


from .errors import BagError, DataError  # noqa: E402  (BagError re-exported: the bag tools' error)


def interface_definitions() -> dict[str, str]:
    """croprow_interfaces' message definitions (type name → .msg text) from its installed share folder in
    this environment's prefix or an AMENT_PREFIX_PATH entry; empty where the package is not installed."""
    import os
    import sys

    prefixes = [sys.prefix, *os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)]
    for prefix in filter(None, prefixes):
        folder = Path(prefix, "share", "croprow_interfaces", "msg")
        if folder.is_dir():
            return {f"croprow_interfaces/msg/{f.stem}": f.read_text() for f in sorted(folder.glob("*.msg"))}
    return {}


def typestore():
    """ROS 2 Jazzy's types, and croprow_interfaces' where installed (bags of the typed line decode, and
    bags written with it carry its definition)."""
    from rosbags.typesys import get_types_from_msg

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in interface_definitions().items():
        types.update(get_types_from_msg(text, name))
    if types:
        store.register(types)
    return store


def decode(store, data: bytes, msgtype: str):
    """One CDR message of ``msgtype``; DataError when it does not deserialise (a corrupt record)."""
    from rosbags.serde import SerdeError

    try:
        return store.deserialize_cdr(data, msgtype)
    except (SerdeError, ValueError, struct.error) as exc:
        raise DataError(f"a {msgtype} message cannot be decoded: {exc}") from None


@dataclass(frozen=True)
class Upgrade:
    """How a topic's message in an earlier encoding becomes the type its live nodes use now: ``new_type``, and
    ``convert`` (serialized old → serialized new; the contract's DataError when a message does not decode)."""
    new_type: str
    convert: Callable[[bytes], bytes]


def upgrade_of(topic: str, msgtype: str) -> Upgrade | None:
    """The upgrade of ``topic``'s messages of ``msgtype`` when it is one of croprow's earlier encodings (the
    line as PolygonStamped, the mission state as a JSON String), else None: replays and ``bag detect`` of an
    old bag put one type, the live one, on each topic."""
    from . import names
    from .line_msg import LINE_TYPE, POLYGON_LINE_TYPE, upgrade_line_data
    from .mission_msg import JSON_MISSION_TYPE, MISSION_TYPE, upgrade_mission_data

    return {(names.LINE, POLYGON_LINE_TYPE): Upgrade(LINE_TYPE, upgrade_line_data),
            (names.MISSION, JSON_MISSION_TYPE): Upgrade(MISSION_TYPE, upgrade_mission_data)}.get((topic, msgtype))


def storage_of(path: Path) -> str:
    """'mcap' or 'sqlite3', from the bag folder's files."""
    path = Path(path)
    if path.is_file():
        path = path.parent
    return "mcap" if any(path.glob("*.mcap")) else "sqlite3"


def open_reader(path: Path) -> Reader:
    """Open a rosbag2 folder (or its .mcap/.db3 file's folder) for reading, with readable errors."""
    path = Path(path)
    if path.is_file() and path.suffix in (".mcap", ".db3"):
        path = path.parent
    if not path.exists():
        raise BagError(f"bag not found: {path}")
    if not (path / "metadata.yaml").is_file():
        raise BagError(f"{path} is not a rosbag2 bag (no metadata.yaml)")
    reader = Reader(path)
    try:
        reader.open()
    except Exception as exc:  # rosbags raises its own and lower-level errors for corrupt files
        raise BagError(f"bag {path} cannot be read: {exc.__class__.__name__}: {exc}") from None
    return reader


@dataclass
class TopicInfo:
    topic: str
    msgtype: str
    count: int


def bag_info(path: Path) -> dict:
    """What ``ros2 bag info`` shows: storage, duration, start/end, messages and topics."""
    reader = open_reader(path)
    try:
        topics = {}
        for c in reader.connections:
            t = topics.setdefault(c.topic, TopicInfo(c.topic, c.msgtype, 0))
            t.count += c.msgcount
        start, end = reader.start_time, reader.end_time
        storage = storage_of(path)
        return {"path": str(path), "storage": storage, "compression": compression_of(reader),
                "messages": reader.message_count,
                "duration_s": max(0, end - start) / 1e9 if reader.message_count else 0.0,
                "start_ns": start if reader.message_count else None, "end_ns": end if reader.message_count else None,
                "topics": [t.__dict__ for t in sorted(topics.values(), key=lambda t: t.topic)]}
    finally:
        reader.close()


def compression_of(reader: Reader) -> str:
    """'none', 'zstd (message)', 'zstd (file)' (rosbag2's compression) or 'zstd (chunks)' / 'lz4 (chunks)' (mcap's)."""
    if reader.compression_mode:
        return f"{reader.compression_format} ({reader.compression_mode})"
    chunks = {c.compression for st in getattr(reader.storage, "storages", []) for c in getattr(st, "chunks", [])}
    chunks.discard("")
    return f"{', '.join(sorted(chunks))} (chunks)" if chunks else "none"


def select_connections(reader: Reader, topics: list[str] | None):
    """Connections of ``topics`` (all when None); a missing topic raises BagError listing what exists."""
    if not topics:
        return list(reader.connections)
    have = {c.topic for c in reader.connections}
    missing = [t for t in topics if t not in have]
    if missing:
        raise BagError(f"topic(s) {', '.join(missing)} not in the bag; it has: {', '.join(sorted(have)) or 'nothing'}")
    return [c for c in reader.connections if c.topic in topics]


def _listed(topics: list[dict]) -> str:
    return ", ".join(f"{t['topic']} [{t['msgtype'].rsplit('/', 1)[-1]}]" for t in topics) or "none"


def choose_image_topic(topics: list[dict], wanted: str | None = None, bag: Path | str = "") -> dict:
    """The image topic ({topic, msgtype, count} of ``bag_info``) that perception runs on: one rule for
    ``croprow launch replay`` and ``croprow bag detect`` (IMAGE_TOPIC_HELP says it to the user).

    ``wanted`` when given; else the only image topic; else the colour stream (``/color/`` in the name:
    realsense2_camera's ``…/color/image_raw``, Clearpath's ``…/color/image``, not ``aligned_depth_to_color``),
    its CompressedImage variant first: perception decodes JPEG at a reduced scale, and it is the stream a
    robot on stock DDS settings delivers whole. BagError listing the bag's image topics otherwise."""
    images = sorted((t for t in topics if t["msgtype"] in IMAGE_TYPES), key=lambda t: t["topic"])
    where = f"bag {bag}" if str(bag) else "the bag"
    if not images:
        have = ", ".join(f"{t['topic']} [{t['msgtype']}]" for t in topics) or "nothing"
        raise BagError(f"{where} has no Image or CompressedImage topic; it has: {have}")
    if wanted:
        for t in images:
            if t["topic"] == wanted:
                return t
        raise BagError(f"--image-topic {wanted} is not an image topic of {where}; its image topics: {_listed(images)}")
    if len(images) == 1:
        return images[0]
    colour = [t for t in images if "/color/" in t["topic"] + "/"]
    if len(colour) > 1:
        compressed = [t for t in colour if t["msgtype"].endswith("CompressedImage")]
        colour = compressed or colour
    if len(colour) > 1:  # several colour cameras: realsense2_camera's default names, else the user says
        colour = [t for t in colour if t["topic"] in ("/camera/camera/color/image_raw/compressed",
                                                      "/camera/camera/color/image_raw")][:1]
    if len(colour) != 1:
        raise BagError(f"{where} has several image topics and no single colour stream; choose one with "
                       f"--image-topic: {_listed(images)}")
    return colour[0]


class BagWriter:
    """A rosbag2 writer that only shows the bag under its final name once it is complete."""

    def __init__(self, path: Path, storage: str = "mcap", compression: str = "none") -> None:
        if storage not in STORAGES:
            raise BagError(f"unknown storage {storage!r} (mcap or sqlite3)")
        if compression not in COMPRESSIONS:
            raise BagError(f"unknown compression {compression!r} ({' or '.join(COMPRESSIONS)})")
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"output {self.path} exists already; choose another name or remove it")
        self.partial = self.path.with_name(self.path.name + ".partial")
        if self.partial.exists():
            import shutil

            shutil.rmtree(self.partial)
        self.writer = Writer(self.partial, version=9, storage_plugin=STORAGES[storage])
        if compression == "zstd":
            mode = CompressionMode.STORAGE if storage == "mcap" else CompressionMode.MESSAGE
            self.writer.set_compression(mode, CompressionFormat.ZSTD)
        self.writer.open()
        self.store = typestore()
        self.connections: dict[str, object] = {}
        self.count = 0

    def connection(self, topic: str, msgtype: str, msgdef: str | None = None, rihs01: str | None = None):
        if topic not in self.connections:
            kwargs = {"msgdef": msgdef, "rihs01": rihs01} if msgdef else {"typestore": self.store}
            self.connections[topic] = self.writer.add_connection(topic, msgtype, **kwargs)
        return self.connections[topic]

    def write(self, topic: str, msgtype: str, stamp_ns: int, data: bytes, msgdef: str | None = None,
              rihs01: str | None = None) -> None:
        self.writer.write(self.connection(topic, msgtype, msgdef, rihs01), int(stamp_ns), data)
        self.count += 1

    def close(self) -> Path:
        """Finish the bag and give it its final name."""
        self.writer.close()
        self.partial.rename(self.path)
        # rosbags names the storage file after the folder: keep ros2 bag's convention after the rename
        for f in self.path.iterdir():
            if f.stem == self.partial.name and f.suffix in (".mcap", ".db3"):
                target = self.path / f"{self.path.name}_0{f.suffix}"
                f.rename(target)
                meta = self.path / "metadata.yaml"
                meta.write_text(meta.read_text().replace(f.name, target.name))
        return self.path

    def abort(self) -> None:
        import shutil

        try:
            self.writer.close()
        except Exception:
            pass
        shutil.rmtree(self.partial, ignore_errors=True)
