"""croprow_interfaces: the package imports from the venv, the line converts field by field, a plain rclpy
subscriber in another process reads its named fields, and lines in the PolygonStamped encoding (old bags)
still decode. Skipped where the interface package is not built (``make setup`` builds it)."""
import contextlib
import dataclasses
import json
import math
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

msgs = pytest.importorskip("croprow_interfaces.msg", reason="croprow_interfaces is not built (make setup)")
actions = pytest.importorskip("croprow_interfaces.action")

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from croprow_msgs_py import names, qos  # noqa: E402
from croprow_msgs_py.bags import BagWriter, decode, open_reader, typestore  # noqa: E402
from croprow_msgs_py.line import CropRowLine  # noqa: E402
from croprow_msgs_py.line_msg import (  # noqa: E402
    LINE_TYPE,
    POLYGON_LINE_TYPE,
    LineMessageError,
    decode_line,
    encode_line,
    line_from_interface_msg,
    line_from_msg,
    line_message_type,
    line_to_interface_msg,
    line_to_msg,
    upgrade_line_data,
)

pytestmark = [pytest.mark.unit]

# every field different and exact in float32, so that a swapped or narrowed field shows
FULL = CropRowLine(stamp_sec=1712, stamp_nanosec=250_000_000, frame_id="camera_color_optical_frame", width=640,
                   height=360, found=True, lx1=301.25, lx2=330.5, confidence=0.875, anchor_fallback=True,
                   latency_ms=12.75, row_offset_m=0.0625, row_heading_rad=-0.125, row_curvature=0.03125,
                   curve_confidence=0.75, curve_near_m=1.25, curve_far_m=4.5,
                   curve_px=((330.5, 359.0), (320.25, 250.0), (310.0, 120.5)), row_end_m=3.5,
                   row_end_confidence=0.625, row_spacing_m=0.75)
# the message's name for each field of the line model (the contract a C++ node or a tool reads)
NAMES = {"stamp_sec": "header.stamp.sec", "stamp_nanosec": "header.stamp.nanosec", "frame_id": "header.frame_id",
         "width": "image_width_px", "height": "image_height_px", "found": "detected", "lx1": "x_top_px",
         "lx2": "x_bottom_px", "confidence": "confidence", "anchor_fallback": "anchor_fallback",
         "latency_ms": "latency_ms", "row_offset_m": "curve.offset_m", "row_heading_rad": "curve.heading_rad",
         "row_curvature": "curve.curvature_1pm", "curve_confidence": "curve.confidence",
         "curve_near_m": "curve.near_m", "curve_far_m": "curve.far_m", "row_spacing_m": "curve.row_spacing_m",
         "row_end_m": "row_end.distance_m", "row_end_confidence": "row_end.confidence"}


def field(msg, dotted: str):
    for part in dotted.split("."):
        msg = getattr(msg, part)
    return msg


def same(a: CropRowLine, b: CropRowLine) -> list[str]:
    """Fields that differ (NaN equals NaN)."""
    out = []
    for f in dataclasses.fields(CropRowLine):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if not (x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))):
            out.append(f"{f.name}: {x!r} != {y!r}")
    return out


def test_the_package_imports_with_its_types_and_constants():
    from croprow_bringup.msgtypes import get_message

    assert get_message(LINE_TYPE) is msgs.CropRowLine
    for cls in (msgs.CropRowLine, msgs.RowCurve, msgs.RowEnd, msgs.MissionState):
        assert cls.get_fields_and_field_types(), cls
    assert msgs.MissionState.STATE_END_APPROACH == "END_APPROACH"
    goal, feedback, result = actions.FollowRow.Goal(), actions.FollowRow.Feedback(), actions.FollowRow.Result()
    assert {"rows", "at_row_end"} <= set(goal.get_fields_and_field_types())
    assert {"state", "row_index", "distance_m", "lateral_error_m", "heading_error_rad"} \
        <= set(feedback.get_fields_and_field_types())
    assert {"rows_completed", "distance_m", "code", "reason"} <= set(result.get_fields_and_field_types())
    assert actions.FollowRow.Goal.AT_ROW_END_SERPENTINE == "serpentine" and actions.FollowRow.Result.CODE_DONE == 0


def test_the_package_imports_in_a_fresh_interpreter_with_nothing_sourced(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("AMENT_", "COLCON_", "ROS_", "_ROS_WHEELS"))
           and k not in ("PYTHONPATH", "LD_LIBRARY_PATH")}
    code = ("import croprow_interfaces.msg as m, croprow_interfaces.action as a\n"
            "from rclpy.serialization import serialize_message\n"
            "print(len(serialize_message(m.CropRowLine())), a.FollowRow.Goal().rows)")
    res = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path, capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 0, res.stderr


def test_every_field_of_the_line_round_trips_by_name():
    assert set(NAMES) | {"curve_px"} == {f.name for f in dataclasses.fields(CropRowLine)}
    msg = line_to_interface_msg(FULL)
    for name, dotted in NAMES.items():
        assert field(msg, dotted) == getattr(FULL, name), name
    assert msg.curve.fitted and msg.row_end.seen
    assert tuple(zip(msg.curve.image_u_px, msg.curve.image_v_px)) == FULL.curve_px
    wire = deserialize_message(serialize_message(msg), msgs.CropRowLine)
    back = line_from_interface_msg(wire)
    assert back == FULL and back.record() == FULL.record()


@pytest.mark.parametrize("line", [
    CropRowLine(3, 4, "cam", 640, 360, False, latency_ms=7.5),
    CropRowLine(3, 4, "cam", 640, 360, True, 300.0, 310.0, 0.5, latency_ms=7.5),  # a row without a ground curve
    dataclasses.replace(FULL, row_end_m=math.nan, row_end_confidence=0.0, row_spacing_m=math.nan),  # no end seen
], ids=["no_row", "no_curve", "no_row_end"])
def test_partial_lines_round_trip_with_nan_where_nothing_was_measured(line):
    msg = deserialize_message(serialize_message(line_to_interface_msg(line)), msgs.CropRowLine)
    assert not same(line_from_interface_msg(msg), line)
    assert msg.detected == line.found and msg.curve.fitted == line.has_curve and msg.row_end.seen == line.has_row_end
    if not line.found:
        assert math.isnan(msg.x_top_px) and math.isnan(msg.x_bottom_px) and msg.confidence == 0.0
    if not line.has_curve:
        assert math.isnan(msg.curve.offset_m) and math.isnan(msg.curve.curvature_1pm) and not msg.curve.image_u_px
    if not line.has_row_end:
        assert math.isnan(msg.row_end.distance_m) and msg.row_end.confidence == 0.0


def test_contradictory_messages_are_refused():
    bad = line_to_interface_msg(FULL)
    bad.curve.image_v_px = [1.0]
    with pytest.raises(LineMessageError, match="1 v"):
        line_from_interface_msg(bad)
    bad = line_to_interface_msg(FULL)
    bad.detected = False
    with pytest.raises(LineMessageError, match="no detected row"):
        line_from_interface_msg(bad)
    bad = line_to_interface_msg(FULL)
    bad.image_width_px = 0
    with pytest.raises(LineMessageError, match="image size"):
        line_from_interface_msg(bad)
    with pytest.raises(LineMessageError, match="not a crop-row line"):
        decode_line(msgs.RowEnd())
    # decoded but implausible: problem() says so, as for the PolygonStamped encoding
    far = line_to_interface_msg(dataclasses.replace(FULL, row_offset_m=50.0))
    assert "implausible" in line_from_interface_msg(far).problem()


def test_both_encodings_decode_to_the_same_line():
    """decode_line reads the typed message and the PolygonStamped encoding alike."""
    for line in (FULL, CropRowLine(3, 4, "cam", 640, 360, False, latency_ms=7.5)):
        old = deserialize_message(serialize_message(line_to_msg(line)), line_to_msg(line).__class__)
        new = deserialize_message(serialize_message(line_to_interface_msg(line)), msgs.CropRowLine)
        assert not same(decode_line(old), line) and not same(decode_line(new), line)
        assert not same(decode_line(old), line_from_msg(old))


def test_a_bag_of_polygonstamped_lines_still_decodes(tmp_path):
    """A bag recorded before the typed message: read back with rosbags and with rclpy, both decode."""
    lines = [dataclasses.replace(FULL, stamp_sec=10 + i, lx1=300.0 + i) for i in range(3)]
    lines.append(CropRowLine(13, 0, "cam", 640, 360, False, latency_ms=7.5))
    w = BagWriter(tmp_path / "old", "mcap")
    for ln in lines:
        w.write(names.LINE, POLYGON_LINE_TYPE, ln.stamp_sec * 10**9, serialize_message(line_to_msg(ln)))
    w.close()
    store = typestore()
    reader = open_reader(tmp_path / "old")
    try:
        raw = [(c.msgtype, data) for c, _, data in reader.messages()]
    finally:
        reader.close()
    assert [t for t, _ in raw] == [POLYGON_LINE_TYPE] * len(lines)
    from geometry_msgs.msg import PolygonStamped

    for ln, (msgtype, data) in zip(lines, raw):
        assert not same(decode_line(decode(store, data, msgtype)), ln)  # rosbags' message object
        assert not same(decode_line(deserialize_message(data, PolygonStamped)), ln)



def test_the_line_topic_type_is_named_once_and_old_lines_upgrade_to_it():
    """line_message_type() is LINE_TYPE's class; a serialized PolygonStamped line becomes the same line as
    LINE_TYPE (what replay and bag detect do with old bags); data that is no line is a LineMessageError."""
    from croprow_bringup.msgtypes import type_name

    assert type_name(line_message_type()) == LINE_TYPE and type(encode_line(FULL)) is line_message_type()
    for line in (FULL, CropRowLine(13, 0, "cam", 640, 360, False, latency_ms=7.5)):
        data = serialize_message(line_to_msg(line))
        typed = deserialize_message(upgrade_line_data(data), line_message_type())
        assert not same(decode_line(typed), decode_line(deserialize_message(data, line_to_msg(line).__class__)))
    with pytest.raises(LineMessageError):
        upgrade_line_data(b"\x00\x01")
    with pytest.raises(LineMessageError):  # decodes, but is no line: two points
        msg = line_to_msg(FULL)
        msg.polygon.points = msg.polygon.points[:2]
        upgrade_line_data(serialize_message(msg))


def test_a_bag_of_typed_lines_carries_the_definition_and_decodes(tmp_path):
    """Bags written now: the connection holds the message definition and its type hash (what ros2 bag,
    Foxglove and rosbags read the fields by), and rosbags decodes the lines by name."""
    lines = [dataclasses.replace(FULL, stamp_sec=20 + i) for i in range(2)]
    lines.append(CropRowLine(22, 0, "cam", 640, 360, False, latency_ms=7.5))
    w = BagWriter(tmp_path / "typed", "mcap")
    for ln in lines:
        w.write(names.LINE, LINE_TYPE, ln.stamp_sec * 10**9, serialize_message(line_to_interface_msg(ln)))
    w.close()
    reader = open_reader(tmp_path / "typed")
    try:
        (conn,) = reader.connections
        raw = [data for _, _, data in reader.messages()]
    finally:
        reader.close()
    assert conn.msgtype == LINE_TYPE
    assert "float64 offset_m" in conn.msgdef.data and "bool seen" in conn.msgdef.data
    share = Path(msgs.__file__).resolve().parents[5] / "share" / "croprow_interfaces" / "msg" / "CropRowLine.json"
    hashes = {h["type_name"]: h["hash_string"] for h in json.loads(share.read_text())["type_hashes"]}
    assert conn.digest == hashes[LINE_TYPE]  # rosbags' hash of the definition is rosidl's
    store = typestore()
    for ln, data in zip(lines, raw):
        decoded = decode(store, data, LINE_TYPE)
        assert decoded.curve.offset_m == line_to_interface_msg(ln).curve.offset_m or not ln.has_curve
        assert not same(decode_line(decoded), ln)


SUBSCRIBER = r"""
# another team's tool: plain rclpy and the interface package, nothing of croprow's
import json, math, sys
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from croprow_interfaces.msg import CropRowLine

def data(m):
    if hasattr(m, "get_fields_and_field_types"):
        return {k: data(getattr(m, k)) for k in m.get_fields_and_field_types()}
    if hasattr(m, "tolist") or isinstance(m, (list, tuple)):
        return [data(v) for v in m]
    return None if isinstance(m, float) and math.isnan(m) else m

rclpy.init()
node = rclpy.create_node("plain_line_listener")
got = []
reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
node.create_subscription(CropRowLine, sys.argv[1], got.append, reliable)
print("subscribed", flush=True)
while rclpy.ok() and not got:
    rclpy.spin_once(node, timeout_sec=0.1)
print(json.dumps(data(got[0])), flush=True)
node.destroy_node()
rclpy.shutdown()
"""


@contextlib.contextmanager
def talking(topic: str, msg):
    """Publish ``msg`` on ``topic`` every 0.1 s from this process until the block ends."""
    from croprow_msgs_py.probe import Probe

    stop = threading.Event()
    with Probe("typed_line_talker") as probe:
        pub = probe.node.create_publisher(type(msg), topic, qos.RESULT)

        def talk():
            while not stop.is_set():
                pub.publish(msg)
                stop.wait(0.1)

        talker = threading.Thread(target=talk, daemon=True)
        talker.start()
        try:
            yield
        finally:
            stop.set()
            talker.join(timeout=5)


@pytest.mark.graph
def test_a_plain_rclpy_subscriber_in_another_process_reads_named_fields():
    topic = "/croprow/test/typed_line"
    proc = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, topic], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        with talking(topic, line_to_interface_msg(FULL)):
            out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    got = json.loads(out.splitlines()[-1])
    assert got["header"] == {"stamp": {"sec": 1712, "nanosec": 250_000_000}, "frame_id": FULL.frame_id}
    assert got["detected"] is True and got["x_top_px"] == 301.25 and got["x_bottom_px"] == 330.5
    assert got["curve"] == {"fitted": True, "offset_m": 0.0625, "heading_rad": -0.125, "curvature_1pm": 0.03125,
                            "confidence": 0.75, "near_m": 1.25, "far_m": 4.5, "row_spacing_m": 0.75,
                            "image_u_px": [330.5, 320.25, 310.0], "image_v_px": [359.0, 250.0, 120.5]}
    assert got["row_end"] == {"seen": True, "distance_m": 3.5, "confidence": 0.625}


@pytest.mark.graph
def test_topic_list_and_echo_decode_the_typed_line():
    from croprow_bringup.dds import graph_environment

    croprow = [sys.executable, "-m", "croprow_bringup.cli"]
    topic = "/croprow/test/echoed_line"
    with talking(topic, line_to_interface_msg(FULL)):
        listed = subprocess.run(croprow + ["topic", "list", "--wait", "5"], capture_output=True, text=True,
                                timeout=60, env=graph_environment())
        assert f"{topic} [{LINE_TYPE}]" in listed.stdout, listed.stderr
        echoed = subprocess.run(croprow + ["topic", "echo", topic, "--once", "--reliable"], capture_output=True,
                                text=True, timeout=60, env=graph_environment())
    assert echoed.returncode == 0, echoed.stderr
    assert json.loads(echoed.stdout.strip().splitlines()[-1]) == FULL.record()  # the one record, as for PolygonStamped


def test_the_mission_state_round_trips_and_names_every_mission_state():
    from croprow_control.law import StopReason
    from croprow_control.mission import AT_ROW_END, State
    from croprow_msgs_py.mission_msg import MISSION_FIELDS, mission_from_msg, mission_to_msg

    constants = {v for k, v in vars(msgs.MissionState).items() if k.startswith("STATE_") and isinstance(v, str)}
    assert constants == {s.name for s in State}
    goal_modes = {v for k, v in vars(actions.FollowRow.Goal).items() if k.startswith("AT_ROW_END_")}
    assert goal_modes == set(AT_ROW_END)
    record = {"armed": True, "state": State.END_APPROACH.name, "reason": "row end 2.1 m ahead", "rows_done": 2,
              "turns": 1, "at_row_end": "serpentine", "along_row_m": 12.5, "to_row_end_m": None,
              "row_spacing_m": 0.75, "stop_reason": StopReason.ROW_END.name}
    assert set(record) == set(MISSION_FIELDS)
    msg = deserialize_message(serialize_message(mission_to_msg(record)), msgs.MissionState)
    assert math.isnan(msg.to_row_end_m) and msg.state == msgs.MissionState.STATE_END_APPROACH
    assert mission_from_msg(msg) == record
    with pytest.raises(KeyError, match="turns"):
        mission_to_msg({k: v for k, v in record.items() if k != "turns"})


MISSION = {"armed": True, "state": "END_APPROACH", "reason": "row end 2.1 m ahead", "rows_done": 2, "turns": 1,
           "at_row_end": "serpentine", "along_row_m": 12.5, "to_row_end_m": None, "row_spacing_m": 0.75,
           "stop_reason": ""}


def test_the_mission_topic_type_is_named_once_and_old_json_records_still_decode():
    from std_msgs.msg import String

    from croprow_bringup.topic_tool import summarise
    from croprow_msgs_py.mission_msg import (
        JSON_MISSION_TYPE,
        MISSION_TYPE,
        MissionMessageError,
        decode_mission,
        encode_mission,
        mission_message_type,
    )

    assert mission_message_type() is msgs.MissionState and MISSION_TYPE == "croprow_interfaces/msg/MissionState"
    typed = deserialize_message(serialize_message(encode_mission(MISSION)), mission_message_type())
    old = String(data=json.dumps(MISSION))
    assert decode_mission(typed) == decode_mission(old) == MISSION
    assert summarise(names.MISSION, MISSION_TYPE, typed) == summarise(names.MISSION, JSON_MISSION_TYPE, old) == MISSION
    assert summarise("/chatter", JSON_MISSION_TYPE, old) == {"data": old.data}  # another topic's String stays a String
    with pytest.raises(MissionMessageError, match="not JSON"):
        decode_mission(String(data="armed"))
    with pytest.raises(MissionMessageError, match="not a record"):
        decode_mission(String(data="[1, 2]"))
    with pytest.raises(MissionMessageError, match="not a mission state"):
        decode_mission(line_to_interface_msg(FULL))


def test_an_old_json_mission_state_upgrades_to_the_typed_message():
    """What replay and bag detect do with an old bag's mission topic: the JSON record becomes the typed message,
    a field the old record lacks its empty value; a String that is no record is a MissionMessageError."""
    from std_msgs.msg import String

    from croprow_msgs_py.errors import MissionMessageError
    from croprow_msgs_py.mission_msg import decode_mission, mission_message_type, upgrade_mission_data

    def upgraded(record) -> dict:
        data = upgrade_mission_data(serialize_message(String(data=json.dumps(record))))
        return decode_mission(deserialize_message(data, mission_message_type()))

    assert upgraded(MISSION) == MISSION
    older = {k: v for k, v in MISSION.items() if k not in ("row_spacing_m", "stop_reason")}
    assert upgraded(older) == {**older, "row_spacing_m": None, "stop_reason": ""}
    with pytest.raises(MissionMessageError, match="not JSON"):
        upgrade_mission_data(serialize_message(String(data="armed")))
    with pytest.raises(MissionMessageError, match="wrong type"):
        upgraded({**MISSION, "rows_done": "two"})
    with pytest.raises(MissionMessageError, match="not a serialized"):
        upgrade_mission_data(b"\x00\x01")


@pytest.mark.graph
def test_topic_echo_prints_the_mission_record():
    from croprow_bringup.dds import graph_environment
    from croprow_msgs_py.mission_msg import MISSION_TYPE, encode_mission

    croprow = [sys.executable, "-m", "croprow_bringup.cli"]
    topic = "/croprow/test/echoed_mission"
    with talking(topic, encode_mission(MISSION)):
        listed = subprocess.run(croprow + ["topic", "list", "--wait", "5"], capture_output=True, text=True,
                                timeout=60, env=graph_environment())
        assert f"{topic} [{MISSION_TYPE}]" in listed.stdout, listed.stderr
        echoed = subprocess.run(croprow + ["topic", "echo", topic, "--once", "--reliable"], capture_output=True,
                                text=True, timeout=60, env=graph_environment())
    assert echoed.returncode == 0, echoed.stderr
    assert json.loads(echoed.stdout.strip().splitlines()[-1]) == MISSION
