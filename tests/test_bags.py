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
from geometry_msgs.msg import PolygonStamped
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image

from croprow_msgs_py import names, qos
from croprow_msgs_py.bag_replay import replay
from croprow_msgs_py.bags import BagWriter, bag_info, record
from croprow_msgs_py.image_conv import numpy_to_image, rgb_to_compressed
from croprow_msgs_py.line import CropRowLine
from croprow_msgs_py.line_msg import line_from_msg, line_to_msg
from croprow_msgs_py.probe import Probe
from croprow_msgs_py.session import GraphSession, node

CROPROW = [sys.executable, "-m", "croprow_msgs_py.cli"]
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
        lines = probe.record(PolygonStamped, names.LINE, qos.RESULT)
        session.wait_until(lambda: probe.node.count_publishers(names.LINE) > 0, 60, "the perception node")
        time.sleep(1.0)
        yield probe, lines


@pytest.mark.parametrize("storage", STORAGES)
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
def test_bag_detect_equals_live_replay(tmp_path, fixtures, storage, perception):
    probe, lines = perception
    frames = field_frames(fixtures, 5)
    bag = tmp_path / "cam"
    # stamps of their own: the live node's tracker must not compare them with another test's frames
    stamps = write_image_bag(bag, frames, storage, start_s=1_700_100_000 + 100 * STORAGES.index(storage))
    n0 = len(lines)
    replay(bag, rate=0.25, start_delay=30, wait_for=[names.CAMERA_IMAGE])
    probe.wait_for(lambda: len(lines) - n0 >= len(frames), 30, f"live lines (got {len(lines) - n0})")
    live = {(m.header.stamp.sec, m.header.stamp.nanosec): line_from_msg(m) for _, m in lines[n0:]}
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
    w.write(names.LINE, "geometry_msgs/msg/PolygonStamped", 1, serialize_message(
        line_to_msg(CropRowLine(1, 0, "c", 640, 360, False))))
    w.close()
    res = run("bag", "detect", str(noimg), "--out", str(tmp_path / "o3"))
    assert res.returncode == 2 and f"it has: {names.LINE}" in res.stderr
    assert not (tmp_path / "o3").exists()
    # a missing topic names what is there
    res = run("bag", "replay", str(noimg), "--topics", "/nope")
    assert res.returncode == 2 and "/nope" in res.stderr and names.LINE in res.stderr
    # an existing output is never overwritten
    res = run("bag", "detect", str(good), "--out", str(noimg))
    assert res.returncode == 2


def test_unknown_message_type_is_skipped_with_a_warning(tmp_path, fixtures):
    bag = tmp_path / "mixed"
    msgdef = "int32 answer\n"
    write_image_bag(bag, field_frames(fixtures, 2), "mcap", compressed=True,
                    extra=[("/custom", "my_msgs/msg/Answer", 5, b"\x00\x01\x00\x00\x2a\x00\x00\x00", msgdef,
                            "RIHS01_" + "ab" * 32)])
    res = subprocess.run(CROPROW + ["bag", "replay", str(bag), "--start-delay", "0.2"], capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0 and "my_msgs/msg/Answer is not installed; skipped" in res.stderr
    out = tmp_path / "det"
    res = subprocess.run(CROPROW + ["bag", "detect", str(bag), "--out", str(out)], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    topics = {t["topic"] for t in bag_info(out)["topics"]}
    assert "/custom" in topics and names.LINE in topics  # copied with its definition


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

    from croprow_perception.bag_detect import bag_detect
    from croprow_perception.detector import CropRowDetector

    info = CameraInfo(width=640, height=360)
    info.k = [500.0, 0.0, 320.0, 0.0, 510.0, 180.0, 0.0, 0.0, 1.0]
    bag = tmp_path / "with_info"
    write_image_bag(bag, field_frames(fixtures, 2), "mcap", extra=[
        (names.CAMERA_INFO, "sensor_msgs/msg/CameraInfo", 1_700_000_000 * 10**9, serialize_message(info))])
    detector = CropRowDetector(threads=1)
    summary = bag_detect(bag, tmp_path / "out", detector=detector, progress=False, log=sys.stderr)
    assert summary["frames"] == 2
    cam = detector.camera
    assert (cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy) == (640, 360, 500.0, 510.0, 320.0, 180.0)
    rows = [json.loads(x) for x in (tmp_path / "out.jsonl").read_text().splitlines()]
    assert all(r["found"] and r["row_offset_m"] is not None for r in rows)  # the curve columns are filled


def test_bag_detect_names_a_stream_without_colour(tmp_path, fixtures):
    """A mono camera's frames (mono8) are read, flagged in the .jsonl and counted with a warning: the
    network finds rows by colour and a user should not have to guess why none is found. A pale colour
    frame is counted too, with the factor its colour was scaled by (colour.py)."""
    from croprow_perception.corruptions import parse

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


def test_bag_detect_says_which_frames_took_the_mirror_pass(tmp_path, fixtures):
    """network.flip_below (0.8 by default): a frame whose line is unsure is found again with its mirror image;
    the .jsonl marks it and the summary counts it — of the five fixture frames the default network is unsure
    of two (line confidence 0.68 and 0.56) — and ``--network-flip-below 0`` runs none twice."""
    bag = tmp_path / "cam"
    write_image_bag(bag, field_frames(fixtures, 5), "mcap")
    for flags, expected in (([], 2), (["--network-flip-below", "0"], 0)):
        out = tmp_path / f"det{expected}"
        res = subprocess.run(CROPROW + ["bag", "detect", str(bag), "--out", str(out), "--threads", "1", *flags],
                             capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr
        summary = json.loads(res.stdout)
        rows = [json.loads(x) for x in out.with_suffix(".jsonl").read_text().splitlines()]
        assert summary["mirrored_frames"] == sum(bool(r.get("mirrored")) for r in rows) == expected
        assert summary["detector"]["flip_below"] == (0.8 if expected else 0.0)
        assert summary["rows_found"] == 5
