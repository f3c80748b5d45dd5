"""Every careless invocation ends in exactly one ``croprow: …`` line and exit code 2, never a traceback."""
import json
import os
import subprocess
from pathlib import Path

import pytest

pytestmark = [pytest.mark.unit]

ROOT = Path(__file__).resolve().parents[1]
IMAGES = "tests/fixtures/field/image"
CASES = [
    (["bench", "graph", "--width", "0"], "at least 16x16"),
    (["bench", "graph", "--rate", "0"], "--rate > 0"),
    (["bench", "perception", "--frames", "0"], "--frames must be at least 1"),
    (["bench", "sim", "--frames", "0"], "--frames must be at least 1"),
    (["detect", IMAGES, "--tsm-near-strip-start", "0.9", "--out-file", "unused.jsonl"], "near_strip_start=0.9"),
    (["detect", IMAGES, "--tsm-begin", "abc"], "begin: could not convert"),
    (["detect", IMAGES, "--tsm-refine", "maybe"], "refine: expected true/false"),
    (["detect", IMAGES, "--colour-floor", "-1", "--out-file", "unused.jsonl"], "floor=-1.0"),
    (["detect", IMAGES, "--colour-blue-floor", "1.5", "--out-file", "unused.jsonl"], "blue_floor=1.5"),
    (["detect", IMAGES, "--network-flip-average", "twice", "--out-file", "unused.jsonl"],
     "flip_average: expected true/false"),
    (["detect", IMAGES, "--network-flip-below", "1.5", "--out-file", "unused.jsonl"], "flip_below=1.5"),
    (["bench", "perception", "--stream", "tests/fixtures"], "no .jpg or .png images to stream"),
    (["bench", "perception", "--stream", "no/such/folder"], "no such folder of images to stream"),
    (["detect", IMAGES, "--threads", "0"], "--threads must be >= 1"),
    (["detect", IMAGES, "--model", "missing.pt"], "model file not found"),
    (["detect", IMAGES, "--out-file", "unused/x.jsonl"], "--out-file unused/x.jsonl: folder unused does not exist"),
    (["detect", IMAGES, "--out", "unused.jsonl"], "--out is now --out-file"),
    (["eval"], "no data folder: give --data DIR or set CROPROW_DATA"),
    (["eval", "--data", "tests"], "is not a CRDLD-style folder"),
    (["eval", "--data", "tests/fixtures/field", "--baseline", "missing", "--out", "unused"], "baseline not found"),
    (["eval", "--data", "tests/fixtures/field", "--baseline", "README.md", "--out", "unused"],
     "not a croprow eval per-image record"),
    (["eval", "--data", "tests/fixtures/field", "--pred", "README.md", "--out", "unused"],
     "not a croprow detect record"),
    (["eval", "--data", "tests/fixtures/field", "--pred", "/dev/null", "--out", "unused"], "no croprow detect records"),
    (["robustness", "--data", "tests/fixtures/field", "--corruption", "blur:3", "--out", "unused"],
     "unknown corruption 'blur'"),
    (["robustness", "--data", "tests/fixtures/field", "--corruption", "jpeg:0", "--out", "unused"],
     "JPEG quality must be 1..100"),
    (["eval", "--data", "tests/fixtures/field", "--block", "0", "--out", "unused"],
     "--block must be auto or a whole number of images >= 1"),
    (["train"], "no data folder"),
    (["train", "--data", "tests/fixtures/field", "--label-thin", "-1", "--out", "unused"], "--label-thin >= 0"),
    (["train", "--data", "tests/fixtures/field", "--epochs", "0", "--out", "unused"], "--epochs must be >= 1"),
    (["train", "--data", "tests/fixtures/field", "--colour", "loud", "--out", "unused"], "invalid choice: 'loud'"),
    (["train", "--data", "tests/fixtures/field", "--stem-stride", "3", "--out", "unused"],
     "--stem-stride must be 1 or 2"),
    (["experiment", "servoing", "--set", "nodot"], "section.key=value"),
    (["experiment", "servoing", "--trials", "0"], "--trials must be at least 1"),
    (["experiment", "servoing", "--scenario", "nope"], "scenario file not found"),
    (["sim", "check", "default", "--set", "field.row_spacing=-1"], "row_spacing must be > 0"),
    (["sim", "check", "default", "--set", "field.row_spacng=1"], "unknown key(s) field.row_spacng"),
    (["sim", "dataset", "--frames", "0", "--out", "unused"], "--frames >= 1"),
    (["launch", "robot", "--params", "missing.yaml"], "params file not found"),
    (["launch", "robot", "--respawn", "-1"], "--respawn must be >= 0"),
    (["launch", "replay", "bags/sim_run", "--speed", "0"], "--speed must be > 0"),
    (["launch", "replay"], "needs a BAG"),
    (["launch", "replay", "tests"], "not a rosbag2 bag"),
    (["launch", "robot", "--dds", "bogus"], "invalid choice: 'bogus'"),
    (["launch", "warp"], "invalid choice: 'warp'"),
    (["bag", "info", "missing"], "bag not found"),
    (["bag", "replay", "bags/crdld_field", "--speed", "0"], "--speed must be > 0"),
    (["bag", "replay", "bags/crdld_field", "--rate", "0.5"], "--rate is now --speed"),
    (["bag", "replay", "bags/crdld_field", "--topics", "/nope"], "/nope not in the bag"),
    (["bag", "detect", "missing", "--out", "unused"], "bag not found"),
    (["launch", "replay", "bags/husky_d435i", "--image-topic", "/nope"],
     "--image-topic /nope is not an image topic of bag bags/husky_d435i; its image topics: "
     "/camera/camera/aligned_depth_to_color/image_raw [Image], /camera/camera/color/image_raw [Image], "
     "/camera/camera/color/image_raw/compressed [CompressedImage], /camera/camera/infra1/image_rect_raw [Image], "
     "/camera/camera/infra2/image_rect_raw [Image]"),
    (["bag", "detect", "bags/husky_d435i", "--out", "unused", "--image-topic", "/tf"],
     "--image-topic /tf is not an image topic of bag bags/husky_d435i; its image topics: /camera/camera/aligned"),
    (["bag", "replay", "bags/husky_d435i", "--image-topic", "/camera/camera/imu"], "its image topics:"),
    (["launch", "sim", "--image-topic", "/camera/camera/color/image_raw"],
     "--image-topic is for 'croprow launch replay'"),
    (["bag", "record", "unused", "--compression", "lz4"], "invalid choice: 'lz4'"),
    (["bag", "detect", "bags/sim_run", "--out", "unused", "--colour-blue-floor", "7"], "blue_floor=7.0"),
    (["topic", "echo", "/no/such/topic", "--wait", "1"], "topic /no/such/topic not found"),
    (["topic", "echo", "/rosout", "not/a/type", "--wait", "1"], "not installed"),
    (["launch", "sim", "--compressed"], "--compressed is for 'croprow launch robot'"),
    (["view", "--port", "99999"], "port 0..65535"),
    (["view", "--image-rate", "0"], "image_rate > 0"),
    (["bench", "transport", "--rate", "0"], "--rate > 0"),
    (["bench", "graph", "--duration", "0"], "--duration > 0"),
    (["bench", "soak", "--duration", "0"], "--duration must be > 0"),
    (["dds", "env", "--profile", "bogus"], "invalid choice: 'bogus'"),
    ([], "the following arguments are required: VERB"),
]


@pytest.fixture(scope="module")
def answers(python) -> dict:
    """Each case's (exit code, stderr), every one a process of its own (tests/cli_forks.py)."""
    env = {k: v for k, v in os.environ.items() if k != "CROPROW_DATA"}
    proc = subprocess.run([python, str(ROOT / "tests" / "cli_forks.py")], input=json.dumps([a for a, _ in CASES]),
                          capture_output=True, text=True, timeout=1800, cwd=ROOT, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return {tuple(a): tuple(r) for (a, _), r in zip(CASES, json.loads(proc.stdout))}


@pytest.mark.parametrize("argv,message", CASES, ids=[" ".join(a) or "no-verb" for a, _ in CASES])
def test_careless_arguments_get_one_clear_line(answers, argv, message):
    code, stderr = answers[tuple(argv)]
    errors = [ln for ln in stderr.splitlines() if ln.startswith("croprow:")]
    assert code == 2, (code, stderr[-2000:])
    assert len(errors) == 1 and message in errors[0], stderr[-2000:]
    assert "Traceback" not in stderr
    assert not (ROOT / "unused.jsonl").exists() and not (ROOT / "unused").exists()


def test_the_command_itself_gives_the_one_line(python):
    """The fork runner above stands for ``python -m croprow_bringup.cli``; one case through the real thing."""
    env = {k: v for k, v in os.environ.items() if k != "CROPROW_DATA"}
    proc = subprocess.run([python, "-m", "croprow_bringup.cli", "detect", IMAGES, "--threads", "0"],
                          capture_output=True, text=True, timeout=120, cwd=ROOT, env=env)
    assert proc.returncode == 2 and proc.stderr.strip().splitlines()[-1] == "croprow: --threads must be >= 1", \
        proc.stderr
    assert "Traceback" not in proc.stderr


def test_view_on_a_busy_port_says_so(python):
    import socket

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        proc = subprocess.run([python, "-m", "croprow_bringup.cli", "view", "--port", str(port), "--duration", "5"],
                              capture_output=True, text=True, timeout=60, cwd=ROOT)
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("croprow:")]
    assert proc.returncode == 2 and len(errors) == 1 and f"cannot serve on 127.0.0.1:{port}" in errors[0], proc.stderr
    assert "Traceback" not in proc.stderr
