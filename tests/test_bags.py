"""rosbag2 round trips over both storage formats, offline detection and bad bags."""
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image

from croprow_bringup.bag_replay import replay
from croprow_bringup.bag_tools import record
from croprow_bringup.session import GraphSession, node
from croprow_msgs_py import names, qos
from croprow_msgs_py.bags import BagWriter, bag_info, decode, open_reader, typestore
from croprow_msgs_py.image_conv import numpy_to_image, rgb_to_compressed
from croprow_msgs_py.line import CropRowLine
from croprow_msgs_py.line_msg import LINE_TYPE, POLYGON_LINE_TYPE, decode_line, line_message_type, line_to_msg
from croprow_msgs_py.probe import Probe

pytestmark = [pytest.mark.unit]

CROPROW = [sys.executable, "-m", "croprow_bringup.cli"]
STORAGES = ["mcap", "sqlite3"]


def field_frames(fixtures, n=6):
    imgs = sorted((fixtures / "field" / "image").glob("*.jpg"))
    out = []
    for i in range(n):
        bgr = cv2.imread(str(imgs[i % len(imgs)]))
        out.append(cv2.cvtColor(cv2.resize(bgr, (640, 360)), cv2.COLOR_BGR2RGB))
    return out


def write_image_bag(path: Path, frames, storage: str, compressed: bool = False, extra=None,
                    start_s: int = 1_700_000_000) -> list[tuple]:
    """A bag of camera frames at 10 Hz from ``start_s``; returns the (sec, nanosec) stamps."""
    w = BagWriter(path, storage)
    stamps = []
    for i, rgb in enumerate(frames):
        t = start_s * 10**9 + i * 100_000_000
        stamp = Time(sec=t // 10**9, nanosec=t % 10**9)
        stamps.append((stamp.sec, stamp.nanosec))
        if compressed:
            msg = rgb_to_compressed(rgb, "jpeg", 90, stamp, names.CAMERA_OPTICAL_FRAME)
            w.write(names.CAMERA_COMPRESSED, "sensor_msgs/msg/CompressedImage", t, serialize_message(msg))
        else:
            msg = numpy_to_image(rgb, "rgb8", stamp, names.CAMERA_OPTICAL_FRAME)
            w.write(names.CAMERA_IMAGE, "sensor_msgs/msg/Image", t, serialize_message(msg))
    for args in extra or []:
        w.write(*args)
    w.close()
    return stamps


@pytest.fixture(scope="module")
def perception():
    with GraphSession([node("perception", ["-p", "threads:=1"])]) as session:
        probe = session.probe("croprow_test_bags")
        lines = probe.record(line_message_type(), names.LINE, qos.RESULT)
        session.wait_until(lambda: probe.node.count_publishers(names.LINE) > 0, 60, "the perception node")
        time.sleep(1.0)
        yield probe, lines


@pytest.mark.parametrize("storage", STORAGES)
@pytest.mark.graph
def test_record_info_replay_into_live_perception(tmp_path, fixtures, storage, perception):
    probe, lines = perception
    frames = field_frames(fixtures, 6)
    # record: a live publisher of camera frames
    bag = tmp_path / f"rec_{storage}"
    stop = threading.Event()
    rec = threading.Thread(target=record, args=(bag, [names.CAMERA_IMAGE], storage), kwargs={"stop": stop})
    rec.start()
    pub = probe.node.create_publisher(Image, names.CAMERA_IMAGE + "_live", qos.CAMERA_PUB)
    with Probe("croprow_test_camera") as cam:
        cpub = cam.node.create_publisher(Image, names.CAMERA_IMAGE, qos.CAMERA_PUB)
        # the perception node of the fixture is one subscriber, the recorder the other
        cam.wait_for(lambda: cpub.get_subscription_count() >= 2, 20, "the recorder to subscribe")
        time.sleep(0.5)
        sent = []
        for i, rgb in enumerate(frames):
            st = Time(sec=1000 + i, nanosec=0)
            cpub.publish(numpy_to_image(rgb, "rgb8", st, names.CAMERA_OPTICAL_FRAME))
            sent.append((st.sec, st.nanosec))
            time.sleep(0.2)
        time.sleep(1.0)
    stop.set()
    rec.join(timeout=10)
    del pub
    info = bag_info(bag)
    assert info["storage"] == storage
    assert {"topic": names.CAMERA_IMAGE, "msgtype": "sensor_msgs/msg/Image", "count": len(frames)} in info["topics"]
    assert not (tmp_path / f"rec_{storage}.partial").exists()
    # replay: the perception node answers every frame with a line carrying its stamp
    n0 = len(lines)
    # slow enough that perception answers every frame even on a busy 2-core machine (it drops the oldest)
    assert replay(bag, rate=0.25, start_delay=30, wait_for=[names.CAMERA_IMAGE]) == len(frames)
    probe.wait_for(lambda: len(lines) - n0 >= len(frames), 30,
                   f"a line for every replayed frame (got {len(lines) - n0})")
    got = {(m.header.stamp.sec, m.header.stamp.nanosec) for _, m in lines[n0:]}
    assert set(sent) <= got


@pytest.mark.parametrize("storage", STORAGES)
@pytest.mark.graph
def test_bag_detect_equals_live_replay(tmp_path, fixtures, storage, perception):
    probe, lines = perception
    frames = field_frames(fixtures, 5)
    bag = tmp_path / "cam"
    # stamps of their own: the live node's tracker must not compare them with another test's frames
    stamps = write_image_bag(bag, frames, storage, start_s=1_700_100_000 + 100 * STORAGES.index(storage))
    n0 = len(lines)
    replay(bag, rate=0.25, start_delay=30, wait_for=[names.CAMERA_IMAGE])
    probe.wait_for(lambda: len(lines) - n0 >= len(frames), 30, f"live lines (got {len(lines) - n0})")
    live = {(m.header.stamp.sec, m.header.stamp.nanosec): decode_line(m) for _, m in lines[n0:]}
    out = tmp_path / "detected"
    # --track: each frame gated against the last frames' row, as the live node does by default
    res = subprocess.run(CROPROW + ["bag", "detect", str(bag), "--out", str(out), "--threads", "1", "--overlays",
                                    "--track"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "frames/s" in res.stderr
    info = bag_info(out)
    counts = {t["topic"]: t["count"] for t in info["topics"]}
    assert counts == {names.CAMERA_IMAGE: 5, names.LINE: 5, names.OVERLAY: 5}
    offline = [json.loads(x) for x in Path(f"{out}.jsonl").read_text().splitlines()]
    assert Path(f"{out}.csv").is_file() and Path(f"{out}.png").is_file()
    for st, rec in zip(stamps, offline):
        ln = live[st]
        assert rec["found"] == ln.found
        if ln.found:
            assert rec["lx1"] == pytest.approx(ln.lx1, abs=1e-2) and rec["lx2"] == pytest.approx(ln.lx2, abs=1e-2)
            assert rec["confidence"] == pytest.approx(ln.confidence, abs=1e-3)  # gated in both, or in neither
    verdicts = [r["track"] for r in offline]
    assert verdicts[0] == "started" and set(verdicts[1:]) <= {"accepted", "gated", "reset", "missed"}


@pytest.mark.slow
def test_bad_bags_give_clear_errors(tmp_path, fixtures):
    run = lambda *a: subprocess.run(CROPROW + list(a), capture_output=True, text=True, timeout=120)  # noqa: E731
    # not a bag / missing
    res = run("bag", "info", str(tmp_path / "missing"))
    assert res.returncode == 2 and "bag not found" in res.stderr and "Traceback" not in res.stderr
    (tmp_path / "notabag").mkdir()
    res = run("bag", "info", str(tmp_path / "notabag"))
    assert res.returncode == 2 and "no metadata.yaml" in res.stderr
    # truncated: cut the storage file in half
    good = tmp_path / "good"
    write_image_bag(good, field_frames(fixtures, 3), "mcap", compressed=True)
    data = next(good.glob("*.mcap"))
    data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    res = run("bag", "detect", str(good), "--out", str(tmp_path / "o1"))
    assert res.returncode == 2 and "cannot be read" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "o1").exists() and not (tmp_path / "o1.partial").exists()
    # empty bag and a bag without images
    empty = tmp_path / "empty"
    BagWriter(empty, "mcap").close()
    res = run("bag", "detect", str(empty), "--out", str(tmp_path / "o2"))
    assert res.returncode == 2 and "no Image or CompressedImage topic" in res.stderr
    noimg = tmp_path / "noimg"
    w = BagWriter(noimg, "sqlite3")
    w.write(names.LINE, POLYGON_LINE_TYPE, 1, serialize_message(
        line_to_msg(CropRowLine(1, 0, "c", 640, 360, False))))
    w.close()
    res = run("bag", "detect", str(noimg), "--out", str(tmp_path / "o3"))
    assert res.returncode == 2 and f"it has: {names.LINE}" in res.stderr
    assert not (tmp_path / "o3").exists()
    for verb in (["launch", "replay", str(noimg)], ["bag", "replay", str(noimg), "--image-topic", "auto"]):
        res = run(*verb)
        errors = [ln for ln in res.stderr.splitlines() if ln.startswith("croprow:")]
        assert res.returncode == 2 and len(errors) == 1 and "no Image or CompressedImage topic" in errors[0], res.stderr
    # a missing topic names what is there
    res = run("bag", "replay", str(noimg), "--topics", "/nope")
    assert res.returncode == 2 and "/nope" in res.stderr and names.LINE in res.stderr
    # an existing output is never overwritten
    res = run("bag", "detect", str(good), "--out", str(noimg))
    assert res.returncode == 2


@pytest.mark.graph
def test_unknown_message_type_is_skipped_with_a_warning(tmp_path, fixtures):
    bag = tmp_path / "mixed"
    msgdef = "int32 answer\n"
    write_image_bag(bag, field_frames(fixtures, 2), "mcap", compressed=True,
                    extra=[("/custom", "my_msgs/msg/Answer", 5, b"\x00\x01\x00\x00\x2a\x00\x00\x00", msgdef,
                            "RIHS01_" + "ab" * 32)])
    res = subprocess.run(CROPROW + ["bag", "replay", str(bag), "--start-delay", "0.2"], capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "replay: skipped 1 topic(s) whose type is not installed here: /custom [my_msgs/msg/Answer]" in res.stderr
    out = tmp_path / "det"
    res = subprocess.run(CROPROW + ["bag", "detect", str(bag), "--out", str(out)], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    topics = {t["topic"] for t in bag_info(out)["topics"]}
    assert "/custom" in topics and names.LINE in topics  # copied with its definition



@pytest.mark.graph
def test_an_old_bags_lines_and_mission_states_replay_and_detect_as_typed_messages(tmp_path, fixtures):
    """A bag recorded before the typed messages: replay publishes its lines (PolygonStamped) and mission states
    (JSON Strings) as the topics' types now (what the live controller, view and tools hear; the mission state
    latched, as the controller sends it), and bag detect copies them as typed messages, one type on a topic."""
    from std_msgs.msg import String

    from croprow_msgs_py.mission_msg import JSON_MISSION_TYPE, MISSION_TYPE, decode_mission, mission_message_type

    start_s = 1_700_300_000
    old = [CropRowLine(start_s, 50_000_000 + 100_000_000 * i, names.CAMERA_OPTICAL_FRAME, 640, 360, True, 300.0 + i,
                       330.0, 0.75, row_offset_m=0.05, row_heading_rad=0.02, row_curvature=0.01, curve_confidence=0.9,
                       curve_near_m=1.2, curve_far_m=7.0) for i in range(3)]
    old.append(CropRowLine(start_s, 350_000_000, names.CAMERA_OPTICAL_FRAME, 640, 360, False))
    # an old controller's records: the last one from before row_spacing_m and stop_reason were sent
    missions = [{"armed": True, "state": "FOLLOW_ROW", "reason": "", "rows_done": 0, "turns": 0,
                 "at_row_end": "stop", "along_row_m": 1.5, "to_row_end_m": None, "row_spacing_m": 0.75,
                 "stop_reason": ""},
                {"armed": False, "state": "DONE", "reason": "rows done", "rows_done": 1, "turns": 0,
                 "at_row_end": "stop", "along_row_m": 9.0, "to_row_end_m": 0.0}]
    bag = tmp_path / "old"
    frames = write_image_bag(bag, field_frames(fixtures, 2), "mcap", compressed=True, start_s=start_s, extra=[
        *((names.LINE, POLYGON_LINE_TYPE, start_s * 10**9 + ln.stamp_nanosec, serialize_message(line_to_msg(ln)))
          for ln in old),
        *((names.MISSION, JSON_MISSION_TYPE, start_s * 10**9 + 120_000_000 + i,
           serialize_message(String(data=json.dumps(m)))) for i, m in enumerate(missions))])

    def key(ln: CropRowLine) -> tuple:  # to float32's precision, the PolygonStamped encoding's
        return ln.stamp_nanosec, ln.found, round(ln.lx1, 3) if ln.found else None, \
            round(ln.row_offset_m, 6) if ln.found else None

    expected = [key(ln) for ln in old]
    upgraded_last = {**missions[1], "row_spacing_m": None, "stop_reason": ""}
    with Probe("croprow_test_old_lines") as probe:
        lines = probe.record(line_message_type(), names.LINE, qos.RESULT)
        heard = probe.record(mission_message_type(), names.MISSION, qos.LATCHED)
        assert replay(bag, topics=[names.LINE, names.MISSION], start_delay=30,
                      wait_for=[names.LINE, names.MISSION]) == len(old) + len(missions)
        probe.wait_for(lambda: len(lines) >= len(old) and heard and decode_mission(heard[-1][1])["state"] == "DONE",
                       30, f"the replayed lines and mission states (got {len(lines)}, {len(heard)})")
    assert [key(decode_line(m)) for _, m in lines] == expected
    assert decode_mission(heard[-1][1]) == upgraded_last
    out = tmp_path / "det"
    res = subprocess.run(CROPROW + ["bag", "detect", str(bag), "--out", str(out), "--threads", "1"],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    counts = {t["topic"]: (t["msgtype"], t["count"]) for t in bag_info(out)["topics"]}
    assert counts[names.LINE] == (LINE_TYPE, len(old) + len(frames))
    assert counts[names.MISSION] == (MISSION_TYPE, len(missions))
    store = typestore()
    reader = open_reader(out)
    try:
        copied = [decode_line(decode(store, d, c.msgtype)) for c, _, d in reader.messages() if c.topic == names.LINE]
        states = [decode(store, d, c.msgtype) for c, _, d in reader.messages() if c.topic == names.MISSION]
    finally:
        reader.close()
    # the recorded lines (bag detect's own are at the frames' stamps, 0 and 100 ms)
    assert sorted(key(ln) for ln in copied if ln.stamp_nanosec % 100_000_000) == sorted(expected)
    assert [(m.state, m.rows_done, m.armed) for m in states] == [("FOLLOW_ROW", 0, True), ("DONE", 1, False)]


def test_corrupt_image_message_is_reported_and_skipped(tmp_path, fixtures):
    bag = tmp_path / "badframe"
    bad = Image(height=360, width=640, encoding="rgb8", step=1920)
    bad.data = bytes(100)
    write_image_bag(bag, field_frames(fixtures, 2), "sqlite3", extra=[
        (names.CAMERA_IMAGE, "sensor_msgs/msg/Image", 1_800_000_000 * 10**9, serialize_message(bad))])
    out = tmp_path / "det"
    res = subprocess.run(CROPROW + ["bag", "detect", str(bag), "--out", str(out)], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0 and "data length 100" in res.stderr
    summary = json.loads(res.stdout)
    assert summary["frames"] == 3 and summary["bad_frames"] == 1


def test_bag_detect_takes_the_ground_geometry_from_the_bags_camera_info(tmp_path, fixtures):
    from sensor_msgs.msg import CameraInfo

    from croprow_perception.detector import CropRowDetector, DetectorConfig
    from croprow_perception.ros.bag_detect import bag_detect

    info = CameraInfo(width=640, height=360)
    info.k = [500.0, 0.0, 320.0, 0.0, 510.0, 180.0, 0.0, 0.0, 1.0]
    bag = tmp_path / "with_info"
    write_image_bag(bag, field_frames(fixtures, 2), "mcap", extra=[
        (names.CAMERA_INFO, "sensor_msgs/msg/CameraInfo", 1_700_000_000 * 10**9, serialize_message(info))])
    detector = CropRowDetector(DetectorConfig(threads=1))
    summary = bag_detect(bag, tmp_path / "out", detector=detector, progress=False, log=sys.stderr)
    assert summary["frames"] == 2
    cam = detector.camera
    assert (cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy) == (640, 360, 500.0, 510.0, 320.0, 180.0)
    rows = [json.loads(x) for x in (tmp_path / "out.jsonl").read_text().splitlines()]
    assert all(r["found"] and r["row_offset_m"] is not None for r in rows)  # the curve columns are filled


@pytest.mark.slow
def test_bag_detect_names_a_stream_without_colour(tmp_path, fixtures):
    """A mono camera's frames (mono8) are read, flagged in the .jsonl and counted with a warning: the
    network finds rows by colour and a user should not have to guess why none is found. A pale colour
    frame is counted too, with the factor its colour was scaled by (colour.py)."""
    from croprow_perception.evaluation.corruptions import parse

    bag = tmp_path / "mono"
    grey = [cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY) for rgb in field_frames(fixtures, 2)]
    extra = [(names.CAMERA_IMAGE, "sensor_msgs/msg/Image", (1_700_000_001 + i) * 10**9,
              serialize_message(numpy_to_image(g, "mono8", Time(sec=1_700_000_001 + i), names.CAMERA_OPTICAL_FRAME)))
             for i, g in enumerate(grey)]
    pale = parse("saturation:0.15")(field_frames(fixtures, 1)[0])
    extra.append((names.CAMERA_IMAGE, "sensor_msgs/msg/Image", 1_700_000_003 * 10**9, serialize_message(
        numpy_to_image(pale, "rgb8", Time(sec=1_700_000_003), names.CAMERA_OPTICAL_FRAME))))
    write_image_bag(bag, field_frames(fixtures, 1), "mcap", extra=extra)
    out = tmp_path / "det"
    res = subprocess.run(CROPROW + ["bag", "detect", str(bag), "--out", str(out)], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    assert (summary["frames"], summary["colourless_frames"], summary["pale_frames"]) == (4, 2, 1)
    assert summary["blue_frames"] == 0  # none has less blue than CRDLD's frames (colour.blue_floor)
    # a frame under a yellow cast gets its blue raised by default, and is counted; --colour-blue-floor 0 (as
    # detect's flags): not
    yellow = tmp_path / "yellow"
    write_image_bag(yellow, [parse("white-balance:1.4/1/0.6")(field_frames(fixtures, 1)[0])], "mcap")
    for flags, count in (([], 1), (["--colour-blue-floor", "0"], 0)):
        det = tmp_path / f"det_yellow{count}"
        run = subprocess.run(CROPROW + ["bag", "detect", str(yellow), "--out", str(det), *flags],
                             capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stderr
        raised = [json.loads(x) for x in det.with_suffix(".jsonl").read_text().splitlines()]
        summary = json.loads(run.stdout)
        assert summary["blue_frames"] == count and (raised[0].get("blue_gain", 1.0) > 1.0) == bool(count)
        assert summary["detector"]["blue_floor"] == (0.885 if count else 0.0)  # the summary says how it ran
    assert "2 of 4 frames carry no colour" in res.stderr
    assert "1 of 4 frames had less colour than the network's training frames" in res.stderr
    rows = [json.loads(x) for x in (tmp_path / "det.jsonl").read_text().splitlines()]
    assert [bool(r.get("colourless")) for r in rows] == [False, True, True, False]
    assert [r.get("colour_gain", 1.0) > 1.0 for r in rows] == [False, False, False, True]
    assert len((tmp_path / "det.csv").read_text().splitlines()) == 5  # the CSV keeps its columns


@pytest.mark.slow
def test_bag_detect_says_which_frames_took_the_mirror_pass(tmp_path, fixtures):
    """network.flip_below (0 by default: no mirror pass): at 0.8 a frame whose line is unsure is found again
    with its mirror image; the .jsonl marks it and the summary counts it — of the five fixture frames the
    default network is unsure of two (line confidence 0.68 and 0.56) — and by default none runs twice."""
    bag = tmp_path / "cam"
    write_image_bag(bag, field_frames(fixtures, 5), "mcap")
    for flags, expected in ((["--network-flip-below", "0.8"], 2), ([], 0)):
        out = tmp_path / f"det{expected}"
        res = subprocess.run(CROPROW + ["bag", "detect", str(bag), "--out", str(out), "--threads", "1", *flags],
                             capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr
        summary = json.loads(res.stdout)
        rows = [json.loads(x) for x in out.with_suffix(".jsonl").read_text().splitlines()]
        assert summary["mirrored_frames"] == sum(bool(r.get("mirrored")) for r in rows) == expected
        assert summary["detector"]["flip_below"] == (0.8 if expected else 0.0)
        assert summary["rows_found"] == 5


# --- a bag as a D435i on a Husky records it (bags/husky_d435i, made by bags/make_sample_bags.py husky) -----------

HUSKY = Path(__file__).resolve().parents[1] / "bags" / "husky_d435i"
HUSKY_COUNTS = {  # 2 s: camera 6 Hz, IMU 200 Hz, odometry and /tf 50 Hz, cmd_vel 20 Hz
    "/a200_0000/cmd_vel": 40, "/a200_0000/platform/odom": 100, "/a200_0000/platform/odom/filtered": 100,
    "/camera/camera/aligned_depth_to_color/camera_info": 12, "/camera/camera/aligned_depth_to_color/image_raw": 12,
    "/camera/camera/color/camera_info": 12, "/camera/camera/color/image_raw": 12,
    "/camera/camera/color/image_raw/compressed": 12, "/camera/camera/imu": 400,
    "/camera/camera/infra1/camera_info": 12, "/camera/camera/infra1/image_rect_raw": 12,
    "/camera/camera/infra2/camera_info": 12, "/camera/camera/infra2/image_rect_raw": 12,
    "/tf": 100, "/tf_static": 1}
# as rosbag2_py's tests: every storage plugin, and mcap with zstd chunks (what ros2 bag's mcap presets write)
REAL_STORAGES = {"sqlite3": ("sqlite3", "none"), "mcap": ("mcap", "none"), "mcap+zstd": ("mcap", "zstd")}


def convert(src: Path, out: Path, storage: str, compression: str) -> Path:
    """Every message of ``src`` into a new bag of ``storage``/``compression``, with its receive time.
    ``lz4``: mcap chunks as ros2 bag writes them with ``compression: Lz4``; rosbags reads those but has
    no writer for them, so its mcap writer's chunk compressor is swapped here (rosbags 0.11)."""
    from croprow_msgs_py.bags import open_reader

    reader = open_reader(src)
    w = BagWriter(out, storage, "none" if compression == "lz4" else compression)
    if compression == "lz4":
        import lz4.frame

        w.writer.storage.compression, w.writer.storage.compressor = "lz4", lz4.frame.compress
    try:
        for conn, stamp, data in reader.messages():
            w.write(conn.topic, conn.msgtype, stamp, bytes(data))
    finally:
        reader.close()
    return w.close()


@pytest.fixture(scope="module", params=list(REAL_STORAGES))
def husky_bag(request, tmp_path_factory):
    """The shipped bag (mcap + zstd) as it is, or converted into the other storage."""
    storage, compression = REAL_STORAGES[request.param]
    if (storage, compression) == ("mcap", "zstd"):
        return HUSKY
    return convert(HUSKY, tmp_path_factory.mktemp("husky") / f"husky_{storage}", storage, compression)


def bag_messages(bag: Path) -> dict[str, list[tuple[int, object]]]:
    """topic → [(receive time ns, decoded message)] read with rosbags (not through croprow's replay)."""
    from croprow_msgs_py.bags import open_reader, typestore

    store, out = typestore(), {}
    reader = open_reader(bag)
    try:
        for conn, stamp, data in reader.messages():
            out.setdefault(conn.topic, []).append((stamp, store.deserialize_cdr(data, conn.msgtype)))
    finally:
        reader.close()
    return out


def test_choose_image_topic_takes_the_colour_stream_and_its_jpeg_first():
    from croprow_msgs_py.bags import BagError, choose_image_topic

    def topics(*items):
        return [{"topic": t, "msgtype": f"sensor_msgs/msg/{ty}", "count": 1} for t, ty in items]

    rs = topics(("/camera/camera/aligned_depth_to_color/image_raw", "Image"),
                ("/camera/camera/color/image_raw", "Image"), ("/camera/camera/infra1/image_rect_raw", "Image"),
                ("/camera/camera/color/camera_info", "CameraInfo"))
    assert choose_image_topic(rs)["topic"] == "/camera/camera/color/image_raw"
    rs += topics(("/camera/camera/color/image_raw/compressed", "CompressedImage"))
    assert choose_image_topic(rs)["topic"] == "/camera/camera/color/image_raw/compressed"
    assert choose_image_topic(rs, "/camera/camera/infra1/image_rect_raw")["topic"].endswith("infra1/image_rect_raw")
    clearpath = topics(("/a200_0000/sensors/camera_0/color/image", "Image"),
                       ("/a200_0000/sensors/camera_0/depth/image", "Image"))
    assert choose_image_topic(clearpath)["topic"] == "/a200_0000/sensors/camera_0/color/image"
    assert choose_image_topic(topics(("/mono", "Image")))["topic"] == "/mono"  # a bag's only image topic
    two = topics(("/front/color/image", "Image"), ("/rear/color/image", "Image"))
    with pytest.raises(BagError, match="no single colour stream; choose one with --image-topic: /front/color/image"):
        choose_image_topic(two)
    with pytest.raises(BagError, match=r"--image-topic /camera/camera/color/camera_info is not an image topic"):
        choose_image_topic(rs, "/camera/camera/color/camera_info")


@pytest.mark.parametrize("name", ["sqlite3", "sqlite3+zstd", "mcap", "mcap+zstd", "mcap+lz4"])
@pytest.mark.slow
def test_bag_info_lists_every_topic_of_a_real_bag(tmp_path, name):
    storage, _, compression = name.partition("+")
    bag = HUSKY if name == "mcap+zstd" else convert(HUSKY, tmp_path / "b", storage, compression or "none")
    res = subprocess.run(CROPROW + ["bag", "info", str(bag), "--json"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    assert {t["topic"]: t["count"] for t in info["topics"]} == HUSKY_COUNTS
    assert info["storage"] == storage and info["messages"] == sum(HUSKY_COUNTS.values())
    assert info["compression"] == {"": "none", "lz4": "lz4 (chunks)",
                                   "zstd": "zstd (chunks)" if storage == "mcap" else "zstd (message)"}[compression]
    text = subprocess.run(CROPROW + ["bag", "info", str(bag)], capture_output=True, text=True, timeout=120).stdout
    assert "Topic: /tf_static | Type: tf2_msgs/msg/TFMessage | Count: 1" in text
    assert {t: len(m) for t, m in bag_messages(bag).items()} == HUSKY_COUNTS  # every chunk or message decoded


@pytest.mark.slow
def test_bag_detect_runs_on_the_colour_stream_or_the_chosen_topic(tmp_path, husky_bag):
    base = CROPROW + ["bag", "detect", str(husky_bag), "--threads", "1"]
    runs = {"default": [], "raw": ["--image-topic", "/camera/camera/color/image_raw"],
            "infra1": ["--image-topic", "/camera/camera/infra1/image_rect_raw"]}
    summaries = {}
    for name, flags in runs.items():
        out = tmp_path / name
        res = subprocess.run(base + ["--out", str(out), *flags], capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr[-3000:]
        summaries[name] = s = json.loads(res.stdout)
        assert s["frames"] == 12 and s["bad_frames"] == 0
        counts = {t["topic"]: t["count"] for t in bag_info(out)["topics"]}
        assert counts == {**HUSKY_COUNTS, names.LINE: 12}  # every message copied, one line per frame
        assert len(Path(f"{out}.jsonl").read_text().splitlines()) == 12
    assert summaries["default"]["image_topic"] == "/camera/camera/color/image_raw/compressed"
    assert summaries["raw"]["image_topic"] == "/camera/camera/color/image_raw"
    assert summaries["default"]["rows_found"] == summaries["raw"]["rows_found"] == 12  # a drive along a row
    assert summaries["infra1"]["image_topic"] == "/camera/camera/infra1/image_rect_raw"
    assert summaries["infra1"]["colourless_frames"] == 12  # mono8: said, not guessed at


@pytest.mark.graph
def test_replay_plays_the_image_and_the_sensors_on_the_bags_clock(husky_bag):
    """``croprow bag replay --image-topic auto --clock`` (what ``launch replay`` starts) in its own process:
    the colour JPEG, its camera_info, odometry, IMU, TF and /clock reach a subscriber here, each topic
    in order with the bag's header stamps, interleaved as in the bag; depth, infra and the recorded
    cmd_vel stay out."""
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import CameraInfo, CompressedImage, Imu

    try:
        from tf2_msgs.msg import TFMessage
    except ImportError:  # the PyPI ROS wheels have no tf2_msgs: the replay says it skips TF
        TFMessage = None
    deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    played = {"/camera/camera/color/image_raw/compressed": CompressedImage, "/camera/camera/color/camera_info":
              CameraInfo, "/a200_0000/platform/odom": Odometry, "/a200_0000/platform/odom/filtered": Odometry,
              "/camera/camera/imu": Imu}
    if TFMessage is not None:
        played["/tf"] = TFMessage
    held_back = {"/camera/camera/color/image_raw": Image, "/camera/camera/aligned_depth_to_color/image_raw": Image,
                 "/camera/camera/aligned_depth_to_color/camera_info": CameraInfo,
                 "/camera/camera/infra1/image_rect_raw": Image, "/a200_0000/cmd_vel": TwistStamped}
    bag = bag_messages(husky_bag)
    with Probe("croprow_test_real_replay") as probe:
        got = {t: probe.record(cls, t, deep) for t, cls in {**played, **held_back}.items()}
        clock = probe.record(Clock, names.CLOCK, deep)
        static = probe.record(TFMessage, "/tf_static", qos.LATCHED) if TFMessage is not None else None
        proc = subprocess.Popen(CROPROW + ["bag", "replay", str(husky_bag), "--image-topic", "auto", "--clock",
                                           "--speed", "0.5", "--start-delay", "30"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            _, err = proc.communicate(timeout=180)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise
        assert proc.returncode == 0, err[-3000:]
        probe.wait_for(lambda: all(len(got[t]) >= len(bag[t]) for t in played), 30,
                       "every replayed message: " + ", ".join(f"{t} {len(got[t])}/{len(bag[t])}" for t in played))
        time.sleep(0.5)
        if static is not None:
            probe.wait_for(lambda: static, 10, "the latched /tf_static")
    played_count = sum(HUSKY_COUNTS[t] for t in played) + (HUSKY_COUNTS["/tf_static"] if TFMessage else 0)
    assert f"published {played_count} messages" in err, err[-2000:]
    assert ("replay: skipped 8 topic(s) croprow does not replay: /a200_0000/cmd_vel, "
            "/camera/camera/aligned_depth_to_color/camera_info, /camera/camera/aligned_depth_to_color/image_raw, "
            "/camera/camera/color/image_raw, "
            "/camera/camera/infra1/camera_info, /camera/camera/infra1/image_rect_raw, "
            "/camera/camera/infra2/camera_info, /camera/camera/infra2/image_rect_raw") in err, err[-2000:]
    if TFMessage is None:
        assert ("whose type is not installed here: /tf [tf2_msgs/msg/TFMessage], /tf_static [tf2_msgs/msg/TFMessage]"
                in err), err[-2000:]
    else:
        assert [m.transforms[0].child_frame_id for _, m in static[:1]] == ["camera_link"]
    assert len([ln for ln in err.splitlines() if ln.startswith("replay: skipped")]) == 1  # one summary line
    for t in played:  # each topic whole, in order, with the bag's header stamps
        def stamps(msgs):
            return [(m.header.stamp.sec, m.header.stamp.nanosec) for m in msgs]
        assert stamps(m for _, m in got[t]) == stamps(m for _, m in bag[t]), t
    assert all(not got[t] for t in held_back), {t: len(got[t]) for t in held_back}
    # /clock is the bag's time (receive stamps, not header stamps): from its first message to its last
    ticks = [c.clock.sec * 10**9 + c.clock.nanosec for _, c in clock]
    receive = sorted(s for t in played for s, _ in bag[t])
    assert ticks == sorted(ticks) and ticks[0] >= receive[0] and ticks[-1] == receive[-1]
    # interleaved as in the bag: before each image, about as many IMU samples as the bag holds before it
    # (40 of slack: 200 ms of bag time, for a busy machine's bunched deliveries)
    image_topic, imu = "/camera/camera/color/image_raw/compressed", "/camera/camera/imu"
    for (t_img, _), (s_img, _) in zip(got[image_topic], bag[image_topic]):
        arrived = sum(t < t_img for t, _ in got[imu])
        in_bag = sum(s < s_img for s, _ in bag[imu])
        assert abs(arrived - in_bag) <= 40, (arrived, in_bag)


@pytest.mark.graph
def test_replay_clock_goes_on_between_sparse_messages(tmp_path, fixtures):
    """Nodes on use_sim_time run timers (the controller's watchdog) on /clock: it must not stand still
    for the 100 ms between two frames of a 10 Hz bag."""
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import CompressedImage

    bag = tmp_path / "sparse"
    write_image_bag(bag, field_frames(fixtures, 3), "mcap", compressed=True, start_s=1_700_200_000)
    receive = [s for s, _ in bag_messages(bag)[names.CAMERA_COMPRESSED]]
    with Probe("croprow_test_clock") as probe:
        clock = probe.record(Clock, names.CLOCK, qos.RESULT)
        probe.record(CompressedImage, names.CAMERA_COMPRESSED, qos.CAMERA_SUB)  # the replay waits for it
        res = subprocess.run(CROPROW + ["bag", "replay", str(bag), "--clock", "--start-delay", "30"],
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr
        probe.wait_for(lambda: clock and clock[-1][1].clock.sec * 10**9 + clock[-1][1].clock.nanosec == receive[-1],
                       20, "the last frame's /clock")
    ticks = [c.clock.sec * 10**9 + c.clock.nanosec for _, c in clock]
    assert ticks == sorted(ticks) and set(receive) <= set(ticks)
    between = [t for t in ticks if receive[0] < t < receive[-1] and t not in receive]
    assert between, ticks  # at 40 Hz of wall time, several in each 100 ms gap
