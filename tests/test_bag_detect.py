"""Offline detection in batches: the same lines as frame by frame, folders of bags, progress and bad frames."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CompressedImage
from test_bags import CROPROW, field_frames, write_image_bag

from croprow_msgs_py import names
from croprow_msgs_py.bags import IMAGE_TYPES, bag_info, decode, open_reader, typestore

pytestmark = [pytest.mark.unit]

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = [ROOT / "bags" / "crdld_field", ROOT / "bags" / "sim_run"]
PX = 1e-4  # a line's tolerance in pixels between a batch and single frames
RECORD_PX = 1.001e-3  # the same in records, which round lx1 and lx2 to 1e-3 px


@pytest.fixture(scope="module")
def detector():
    from croprow_perception.detector import CropRowDetector, DetectorConfig

    return CropRowDetector(DetectorConfig(threads=1))


def node_inputs(detector, bag: Path):
    """Every image of ``bag`` decoded and prepared as the live node does it (reduced JPEG decode)."""
    from croprow_perception.ros.bag_detect import decode_frame

    reader = open_reader(bag)
    try:
        store = typestore()
        conns = [c for c in reader.connections if c.msgtype in IMAGE_TYPES]
        return [decode_frame(detector, store, data, conn.msgtype) for conn, _, data in reader.messages(conns)]
    finally:
        reader.close()


def same_detection(a, b) -> None:
    assert (a.line is None) == (b.line is None) and a.mirrored == b.mirrored
    if a.line is not None:
        assert abs(a.line.lx1 - b.line.lx1) <= PX and abs(a.line.lx2 - b.line.lx2) <= PX
        assert a.line.confidence == pytest.approx(b.line.confidence, abs=1e-5)
        assert a.line.anchor_fallback == b.line.anchor_fallback
    assert (a.ground is None) == (b.ground is None)
    if a.ground is not None:
        assert a.ground.offset == pytest.approx(b.ground.offset, abs=1e-4)
        assert a.ground.heading == pytest.approx(b.ground.heading, abs=1e-4)


@pytest.mark.parametrize("network", ["default", "mirror_unsure", "mirror_all", "flip_average"])
@pytest.mark.parametrize("bag", SHIPPED, ids=lambda p: p.name)
@pytest.mark.slow
def test_batches_find_the_lines_of_frame_by_frame(detector, bag, network):
    """find_batch (one network pass for the batch, then the mirror pass on the unsure ones as a second) gives each
    frame of the shipped bags the Detection find gives it alone — whatever the batch size, the last one short; with
    the mirror pass on the unsure frames (flip_below 0.8), on every frame (flip_below 1) and with flip_average."""
    from croprow_perception.detector import NetworkParams

    frames = node_inputs(detector, bag)
    detector.network = {"default": NetworkParams(), "mirror_unsure": NetworkParams(flip_below=0.8),
                        "mirror_all": NetworkParams(flip_below=1.0),
                        "flip_average": NetworkParams(flip_average=True)}[network]
    try:
        single = [detector.find(f.prepared.x, f.size) for f in frames]
        batched = {}
        for batch in (7, len(frames)):
            batched[batch] = []
            for i in range(0, len(frames), batch):
                part = frames[i:i + batch]
                batched[batch] += detector.find_batch([f.prepared.x for f in part], [f.size for f in part])
    finally:
        detector.network = NetworkParams()
    mirrored = sum(d.mirrored for d in single)
    # crdld_field: 9 of its 48 frames are unsure, the sim's frames none; with flip_below 1 nearly every frame is
    assert mirrored == {"default": 0, "mirror_unsure": 9 if bag.name == "crdld_field" else 0,
                        "flip_average": len(single)}.get(
        network, mirrored) and (network != "mirror_all" or mirrored > 0.9 * len(single))
    for got in batched.values():
        assert len(got) == len(single)
        for a, b in zip(single, got):
            same_detection(a, b)


def test_frames_prepared_together_keep_their_own_colour_gains(detector, fixtures):
    """prepare_frame returns a frame's colour and blue gains (the frames of a batch are prepared on several
    threads): those prepare leaves on the detector for that frame alone."""
    from concurrent.futures import ThreadPoolExecutor

    from croprow_perception.evaluation.corruptions import parse

    plain = field_frames(fixtures, 1)[0]
    frames = [plain, parse("saturation:0.15")(plain), parse("white-balance:1.4/1/0.6")(plain)] * 4
    with ThreadPoolExecutor(3) as pool:
        together = list(pool.map(detector.prepare_frame, frames))
    for rgb, p in zip(frames, together):
        x = detector.prepare(rgb)
        assert (p.colour_gain, p.blue_gain) == (detector.colour_gain, detector.blue_gain)
        assert np.array_equal(p.x.numpy(), x.numpy())
    assert together[1].colour_gain > 1.0 and together[2].blue_gain > 1.0 and together[0].colour_gain == 1.0


def records(out: Path) -> list[dict]:
    return [json.loads(x) for x in out.with_suffix(".jsonl").read_text().splitlines()]


def run_detect(*args, timeout=600):
    res = subprocess.run(CROPROW + ["bag", "detect", *map(str, args)], capture_output=True, text=True,
                         timeout=timeout)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout), res.stderr


@pytest.mark.parametrize("bag", SHIPPED, ids=lambda p: p.name)
@pytest.mark.slow
def test_bag_detect_in_batches_writes_the_lines_of_one_frame_at_a_time(tmp_path, bag):
    """The CLI's defaults (batches, a decoding thread) against one frame at a time on the network's thread: the
    same records, frame by frame, and a line message at each image's bag time."""
    one, _ = run_detect(bag, "--out", tmp_path / "one", "--offline-batch", "1", "--offline-decode-threads", "0")
    many, err = run_detect(bag, "--out", tmp_path / "many", "--offline-batch", "5")
    assert "frames/s" in err
    a, b = records(tmp_path / "one"), records(tmp_path / "many")
    assert len(a) == len(b) == one["frames"] == many["frames"] > 0
    for ra, rb in zip(a, b):
        assert ra["t"] == rb["t"] and ra["found"] == rb["found"] and ra.get("mirrored") == rb.get("mirrored")
        for key in ("colour_gain", "blue_gain", "colourless"):
            assert ra.get(key) == rb.get(key)
        if ra["found"]:
            assert abs(ra["lx1"] - rb["lx1"]) <= RECORD_PX and abs(ra["lx2"] - rb["lx2"]) <= RECORD_PX
    for key in ("rows_found", "mirrored_frames", "pale_frames", "blue_frames", "bad_frames"):
        assert one[key] == many[key]
    assert (one["batch"], one["decode_threads"], many["batch"], many["decode"]) == (1, 0, 5, "reduced")
    def stamps(path: Path) -> dict:
        reader = open_reader(path)
        try:
            kinds, out = {c.id: c.topic for c in reader.connections}, {}
            for conn, stamp, _ in reader.messages():
                out.setdefault(kinds[conn.id], []).append(stamp)
            return out
        finally:
            reader.close()

    before, after = stamps(bag), stamps(tmp_path / "many")
    # a line at each image's time (besides the lines the bag had: sim_run was recorded with the live node's)
    assert sorted(after[names.LINE]) == sorted(before.get(names.LINE, []) + before[many["image_topic"]])
    assert {t: len(v) for t, v in after.items() if t != names.LINE} == \
        {t: len(v) for t, v in before.items() if t != names.LINE}  # every other message copied


@pytest.mark.graph
def test_bag_detect_of_jpeg_frames_equals_the_live_node(tmp_path, fixtures):
    """1280×720 JPEG frames replayed into a live perception node (compressed:=true; it decodes them at 1/4, its
    reduced_decode) and the same bag through ``bag detect`` in batches: the same lines, frame by frame."""
    import cv2

    from croprow_bringup.bag_replay import replay
    from croprow_bringup.session import GraphSession, node
    from croprow_msgs_py import qos
    from croprow_msgs_py.line_msg import decode_line, line_message_type

    frames = [cv2.resize(rgb, (1280, 720), interpolation=cv2.INTER_AREA) for rgb in field_frames(fixtures, 5)]
    bag = tmp_path / "jpeg"
    stamps = write_image_bag(bag, frames, "mcap", compressed=True, start_s=1_700_200_000)
    with GraphSession([node("perception", ["-p", "threads:=1", "-p", "compressed:=true"])]) as session:
        probe = session.probe("croprow_test_bag_detect")
        lines = probe.record(line_message_type(), names.LINE, qos.RESULT)
        session.wait_until(lambda: probe.node.count_publishers(names.LINE) > 0, 60, "the perception node")
        # slow enough that the node answers every frame on a busy machine (it drops the oldest)
        replay(bag, rate=0.25, start_delay=30, wait_for=[names.CAMERA_COMPRESSED])
        probe.wait_for(lambda: len(lines) >= len(frames), 60, f"live lines (got {len(lines)})")
        live = {(m.header.stamp.sec, m.header.stamp.nanosec): decode_line(m) for _, m in lines}
    # --track: each frame gated against the last frames' row, as the live node does by default
    summary, _ = run_detect(bag, "--out", tmp_path / "det", "--offline-batch", "3", "--track")
    assert summary["decode"] == "reduced"
    offline = records(tmp_path / "det")
    assert len(offline) == len(stamps) and set(stamps) <= set(live)
    for st, rec in zip(stamps, offline):
        ln = live[st]
        assert rec["found"] == ln.found and rec["width"] == 1280 and rec["height"] == 720
        if ln.found:
            assert abs(rec["lx1"] - ln.lx1) <= 1e-2 and abs(rec["lx2"] - ln.lx2) <= 1e-2  # (the message's float32)
            assert rec["confidence"] == pytest.approx(ln.confidence, abs=1e-3)  # gated in both, or in neither


@pytest.mark.slow
def test_a_folder_of_bags_under_one_progress_bar(tmp_path, fixtures):
    """``bag detect DIR`` runs every bag in DIR: OUT/NAME and its .jsonl for each, one summary adding them up (and
    each bag's own), one progress bar over all their frames."""
    folder = tmp_path / "bags"
    folder.mkdir()
    write_image_bag(folder / "a", field_frames(fixtures, 3), "mcap", compressed=True)
    write_image_bag(folder / "b", field_frames(fixtures, 2), "sqlite3", start_s=1_700_000_100)
    (folder / "notes.txt").write_text("not a bag")
    summary, err = run_detect(folder, "--out", tmp_path / "out")
    assert [Path(s["bag"]).name for s in summary["bags"]] == ["a", "b"]
    assert summary["frames"] == 5 and [s["frames"] for s in summary["bags"]] == [3, 2]
    assert summary["rows_found"] == sum(s["rows_found"] for s in summary["bags"])
    for name, n in (("a", 3), ("b", 2)):
        assert len(records(tmp_path / "out" / name)) == n
        counts = {t["topic"]: t["count"] for t in bag_info(tmp_path / "out" / name)["topics"]}
        assert counts[names.LINE] == n
    assert "5/5" in err and "bag detect" in err  # the one bar, over both bags' frames
    assert "5 frames in 2 bags" in err
    res = subprocess.run(CROPROW + ["bag", "detect", str(tmp_path / "out" / "a.csv").replace(".csv", "_none"),
                                    "--out", str(tmp_path / "x")], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "bag not found" in res.stderr
    empty = tmp_path / "nothing"
    empty.mkdir()
    res = subprocess.run(CROPROW + ["bag", "detect", str(empty), "--out", str(tmp_path / "y")], capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 2 and "holds none" in res.stderr and "Traceback" not in res.stderr


def test_a_corrupt_jpeg_frame_is_counted_and_reported(tmp_path, fixtures):
    """A JPEG that cannot be decoded, in the middle of a batch, is a record with its error and a warning; the
    frames around it keep their lines."""
    bag = tmp_path / "cam"
    t = 1_700_000_000 * 10**9 + 150_000_000  # between the second and the third frame
    junk = CompressedImage(format="rgb8; jpeg compressed bgr8", data=b"\xff\xd8\xff\xe0" + bytes(range(256)) * 8)
    junk.header.stamp = Time(sec=t // 10**9, nanosec=t % 10**9)
    write_image_bag(bag, field_frames(fixtures, 4), "mcap", compressed=True,
                    extra=[(names.CAMERA_COMPRESSED, "sensor_msgs/msg/CompressedImage", t, serialize_message(junk))])
    summary, err = run_detect(bag, "--out", tmp_path / "det", "--offline-batch", "3")
    assert summary["frames"] == 5 and summary["bad_frames"] == 1 and summary["rows_found"] == 4
    rows = records(tmp_path / "det")
    assert [("error" in r) for r in rows] == [False, False, True, False, False]
    assert "could not be decoded" in rows[2]["error"] and "skipped" in err and "could not be decoded" in err
    store = typestore()
    reader = open_reader(tmp_path / "det")
    try:
        lines = [decode(store, d, c.msgtype) for c, _, d in reader.messages() if c.topic == names.LINE]
    finally:
        reader.close()
    assert len(lines) == 4  # a frame that could not be read has no line (as before batches)


@pytest.mark.slow
def test_bench_bag_detect_makes_its_bag_and_compares_the_ways(tmp_path, fixtures):
    """``croprow bench bag-detect BAG --make-from IMAGES`` writes a bag of 1280×720 JPEG frames and prints frames/s of
    one frame at a time and of the defaults (no speed is asserted: figures are the bench's)."""
    bag = tmp_path / "stream"
    res = subprocess.run(CROPROW + ["bench", "bag-detect", str(bag), "--make-from", str(fixtures / "field"),
                                    "--make-frames", "6", "--runs", "1", "--json"],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["frames"] == 6 and [w["way"] for w in out["ways"]] == ["one frame at a time", "defaults"]
    assert all(w["frames_per_s_median"] > 0 for w in out["ways"])
    reader = open_reader(bag)
    try:
        conn = next(c for c in reader.connections if c.topic == names.CAMERA_COMPRESSED)
        msg = decode(typestore(), next(reader.messages([conn]))[2], conn.msgtype)
    finally:
        reader.close()
    from croprow_msgs_py.codec import compressed_size

    assert compressed_size(bytes(msg.data)) == (1280, 720)
    res = subprocess.run(CROPROW + ["bench", "bag-detect", str(bag), "--sweep", "1,x/1/1x1"],
                         capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 2 and "--sweep wants" in res.stderr


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
