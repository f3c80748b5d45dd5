"""``croprow adapt`` as a user runs it: self-training on rendered frames (their labels only to score the
result), in a folder and in a bag; frames with no rows and an --out-file naming a shipped model refused."""
import hashlib
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from builtin_interfaces.msg import Time
from rclpy.serialization import serialize_message

from croprow_msgs_py import names
from croprow_msgs_py.bags import BagWriter
from croprow_msgs_py.image_conv import numpy_to_image
from croprow_perception.segmentation.model_io import DEFAULT_MODEL, load_checkpoint

pytestmark = [pytest.mark.unit]

CROPROW = [sys.executable, "-m", "croprow_bringup.cli"]
TIMEOUT = 1800  # s: a loaded machine


def run(*args, timeout=TIMEOUT):
    return subprocess.run([*CROPROW, *map(str, args)], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def rendered(tmp_path_factory) -> Path:
    """Twelve rendered frames with their labels (CRDLD layout)."""
    out = tmp_path_factory.mktemp("adapt") / "sim"
    r = run("sim", "dataset", "--frames", 12, "--out", out, "--seed", 5)
    assert r.returncode == 0, r.stderr
    return out


def _report(model: Path) -> dict:
    return json.loads(model.with_suffix(".adapt.json").read_text())


@pytest.mark.sim
def test_adapt_on_rendered_frames_writes_a_model_that_loads_and_still_finds_their_rows(rendered, tmp_path):
    out = tmp_path / "field.pt"
    r = run("adapt", rendered / "image", "--out-file", out, "--epochs", 1, "--threads", 2)
    assert r.returncode == 0, r.stderr
    model, extra = load_checkpoint(out)
    default, _ = load_checkpoint(DEFAULT_MODEL)
    assert model.config == default.config  # the given model's input size kept
    assert any(not torch.equal(a, b) for a, b in zip(model.state_dict().values(), default.state_dict().values()))
    rep = _report(out)
    assert rep["frames_seen"] == rep["frames_read"] == 12 and rep["kind"] == "folder"
    used = rep["rounds"][0]["pseudo_labels"]
    assert 8 <= used <= 12 and used + sum(rep["before"]["refused"].values()) == 12
    assert extra["pseudo_labels"] == [used]
    assert extra["train_config"] == load_checkpoint(DEFAULT_MODEL)[1]["train_config"]  # its recipe kept
    assert rep["before"]["mean_confidence"] > 0.7 and rep["after"]["mean_confidence"] is not None
    assert out.with_suffix(".adapt.md").read_text().count("| lines found |") == 1
    summary = json.loads(r.stdout)
    assert summary["frames_seen"] == 12 and summary["pseudo_labels"] == [used]
    # scored against the labels the adaptation never saw: a nudged model still finds the rows
    r = run("eval", "--data", rendered, "--model", out, "--out", tmp_path / "eval")
    assert r.returncode == 0, r.stderr
    stats = json.loads((tmp_path / "eval" / "eval.json").read_text())
    overall = stats.get("overall", stats)
    assert overall["detection_rate"] >= 0.9 and overall["dtheta_mean_deg"] < 5.0, overall


@pytest.mark.sim
def test_adapt_on_a_bag_also_asks_consecutive_frames_to_agree(rendered, tmp_path):
    """Each rendered pose twice in a row: a frame after its twin agrees with it, one after another pose not."""
    bag = tmp_path / "drive"
    w = BagWriter(bag, "mcap")
    frames = sorted((rendered / "image").glob("*.jpg"), key=lambda p: int(p.stem))
    for i, path in enumerate(p for p in frames for _ in range(2)):
        rgb = cv2.cvtColor(cv2.resize(cv2.imread(str(path)), (640, 360)), cv2.COLOR_BGR2RGB)
        t = 1_700_000_000 * 10**9 + i * 100_000_000
        msg = numpy_to_image(rgb, "rgb8", Time(sec=t // 10**9, nanosec=t % 10**9), names.CAMERA_OPTICAL_FRAME)
        w.write(names.CAMERA_IMAGE, "sensor_msgs/msg/Image", t, serialize_message(msg))
    w.close()
    out = tmp_path / "drive.pt"
    r = run("adapt", bag, "--out-file", out, "--epochs", 1, "--frames", 0, "--threads", 2)
    assert r.returncode == 0, r.stderr
    rep = _report(out)
    assert rep["kind"] == "bag" and rep["image_topic"] == names.CAMERA_IMAGE and rep["frames_seen"] == 24
    refused = rep["before"]["refused"]
    assert refused["previous_disagrees"] >= 6  # most first twins follow another pose
    # at most the second of each twin and the bag's first frame (no frame before it to disagree)
    assert 8 <= rep["rounds"][0]["pseudo_labels"] <= 13
    load_checkpoint(out)


def _soil(rng: np.random.Generator) -> np.ndarray:
    """A bare-soil frame: brown, clods and stones, no plants."""
    base = np.array([105, 88, 70], np.float32) * rng.uniform(0.7, 1.2)
    noise = cv2.GaussianBlur(rng.normal(0, 1, (360, 640)).astype(np.float32), (0, 0), rng.uniform(1.5, 6))
    img = base[None, None, :] * (1 + 0.25 * noise / (noise.std() + 1e-6))[..., None]
    img += rng.normal(0, 4, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.mark.slow
def test_frames_without_rows_are_refused_in_one_line_and_nothing_is_written(tmp_path):
    folder = tmp_path / "soil"
    folder.mkdir()
    rng = np.random.default_rng(0)
    for i in range(12):
        cv2.imwrite(str(folder / f"{i}.jpg"), cv2.cvtColor(_soil(rng), cv2.COLOR_RGB2BGR))
    out = tmp_path / "soil.pt"
    r = run("adapt", folder, "--out-file", out, "--threads", 2)
    assert r.returncode == 2, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("croprow: the frames show no crop rows the model can find"), r.stderr
    assert "Traceback" not in r.stderr
    assert list(tmp_path.glob("soil*")) == [folder]


@pytest.mark.sim
def test_an_out_naming_a_shipped_model_is_refused_and_the_model_untouched(rendered, tmp_path):
    before = hashlib.sha256(DEFAULT_MODEL.read_bytes()).hexdigest()
    r = run("adapt", rendered / "image", "--out-file", DEFAULT_MODEL, "--epochs", 1)
    assert r.returncode == 2 and r.stderr.strip().startswith("croprow: --out-file"), r.stderr
    assert "shipped" in r.stderr
    assert hashlib.sha256(DEFAULT_MODEL.read_bytes()).hexdigest() == before
    assert not list(DEFAULT_MODEL.parent.glob("*.adapt.*"))
    # and the model it adapts, given as a file of its own
    mine = tmp_path / "mine.pt"
    mine.write_bytes(DEFAULT_MODEL.read_bytes())
    r = run("adapt", rendered / "image", "--model", mine, "--out-file", mine)
    assert r.returncode == 2 and "is the model adapted from" in r.stderr, r.stderr


@pytest.mark.sim
def test_bad_settings_are_refused_before_any_work(rendered, tmp_path):
    r = run("adapt", rendered / "image", "--out-file", tmp_path / "x.pt", "--min-confidence", 1.5)
    assert r.returncode == 2 and r.stderr.startswith("croprow: ") and "min_confidence" in r.stderr, r.stderr
    r = run("adapt", tmp_path / "nothing_here", "--out-file", tmp_path / "x.pt")
    assert r.returncode == 2 and "neither a folder of images nor a rosbag2 bag" in r.stderr, r.stderr
    assert not (tmp_path / "x.pt").exists()
