"""Launcher and topic tools as a user runs them (subprocesses, real DDS)."""
import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from geometry_msgs.msg import TwistStamped

from croprow_bringup.dds import graph_environment
from croprow_bringup.launcher import Graph, param_file_args
from croprow_bringup.session import LogSink, node
from croprow_msgs_py import names, qos
from croprow_msgs_py.errors import ConfigError
from croprow_msgs_py.line import RECORD_FIELDS, CropRowLine
from croprow_msgs_py.line_msg import LINE_TYPE, decode_line, encode_line, line_message_type
from croprow_msgs_py.probe import Probe

pytestmark = [pytest.mark.unit]

CROPROW = [sys.executable, "-m", "croprow_bringup.cli"]


@pytest.mark.graph
def test_missing_model_stops_the_graph_with_a_clear_message(tmp_path):
    out = LogSink()
    code = Graph([node("perception", ["-p", f"model_path:={tmp_path / 'nope.pt'}"])], out=out).run(duration=60)
    assert code == 2
    assert "model file not found" in out.text() and "[perception]" in out.text()


@pytest.mark.graph
def test_corrupt_model_file_is_reported(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"this is not a checkpoint")
    out = LogSink()
    code = Graph([node("perception", ["-p", f"model_path:={bad}"])], out=out).run(duration=60)
    assert code == 2 and "not a readable torch checkpoint" in out.text()


@pytest.mark.parametrize("arg, says", [("threads:=0", "out of range"), ("adaptive_threads:=maybe", "expecting type")])
@pytest.mark.graph
def test_a_refused_start_up_parameter_is_one_fatal_line(arg, says):
    out = LogSink()
    code = Graph([node("perception", ["-p", arg])], out=out).run(duration=60)
    text = out.text()
    assert code == 2 and "[FATAL] parameter refused" in text and says in text and "Traceback" not in text


def test_a_respawned_controller_on_the_robot_comes_back_disarmed():
    """--armed arms the controller at start only: one that crashed and is restarted by --respawn waits for an
    operator's arm (and brings itself up: no lifecycle manager watches a restart)."""
    from croprow_bringup.cli import build_parser
    from croprow_bringup.commands import graph_nodes

    args = build_parser().parse_args(["launch", "robot", "--armed", "--respawn", "2"])
    (controller,) = [spec for spec in graph_nodes(args, []) if spec.name == "controller"]

    def last(ros_args, name):  # rclpy takes the last -p of a name
        return [a.split(":=")[1] for a in ros_args if a.startswith(f"{name}:=")][-1]

    assert (last(controller.ros_args, "armed_on_start"), last(controller.ros_args, "managed")) == ("true", "true")
    assert (last(controller.respawn_ros_args, "armed_on_start"), last(controller.respawn_ros_args, "managed")) == \
        ("false", "false")


@pytest.mark.graph
def test_respawn_is_bounded(tmp_path):
    """A node that keeps dying is restarted --respawn times, then the graph stops with its exit code."""
    out = LogSink()
    graph = Graph([node("perception", ["-p", f"model_path:={tmp_path / 'nope.pt'}"], respawn=2)], out=out)
    t0 = time.monotonic()
    assert graph.run(duration=120) == 2
    assert time.monotonic() - t0 < 110, "the graph must give up once the respawns are used up"
    text = out.text()
    assert graph.respawns == {"perception": 2}
    assert "respawning (1/2)" in text and "respawning (2/2)" in text and "respawning (3/2)" not in text
    assert text.count("model file not found") == 3


def test_params_file_is_validated(tmp_path):
    good = tmp_path / "p.yaml"
    good.write_text("/**:\n  ros__parameters:\n    linear_speed_mps: 0.3\n")
    assert param_file_args(good) == ["--params-file", str(good.resolve())]
    bad = tmp_path / "bad.yaml"
    bad.write_text("linear_speed_mps: 0.3\n")
    with pytest.raises(ConfigError, match="ros__parameters"):
        param_file_args(bad)
    with pytest.raises(ConfigError, match="not found"):
        param_file_args(tmp_path / "missing.yaml")


@pytest.mark.graph
def test_launch_robot_forwards_params_and_stops_cleanly_on_sigint(tmp_path):
    params = tmp_path / "p.yaml"
    params.write_text("/**:\n  ros__parameters:\n    linear_speed_mps: 0.25\n    threads: 1\n")
    proc = subprocess.Popen(CROPROW + ["launch", "robot", "--compressed", "--params", str(params),
                                       "--ros-args", "-p", "w2:=3.0"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=graph_environment())
    out = []
    deadline = time.monotonic() + 90
    for line in proc.stdout:
        out.append(line)
        if line.startswith("[launch] lifecycle:"):
            break
        assert time.monotonic() < deadline, "".join(out)
    # both nodes come up through their lifecycle, driven by the lifecycle manager the launcher starts
    assert line == "[launch] lifecycle: perception configured, active; controller configured, active\n", out
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    rest, _ = proc.communicate(timeout=30)
    text = "".join(out) + rest
    assert proc.returncode == 0, text
    assert "V* = 0.25 m/s" in text and "w2 = 3.0" in text
    # image_transport naming: --compressed subscribes the camera's /compressed stream
    assert f"listening on {names.CAMERA_COMPRESSED} (CompressedImage)" in text
    assert "[launch] all nodes stopped (exit code 0)" in text
    assert "shutting down (SIGINT): croprow_controller deactivated; croprow_perception deactivated" in text
    started = [ln for ln in text.splitlines() if ln.startswith("[launch] started")]
    assert [ln.split()[2] for ln in started] == ["perception", "controller", "lifecycle"]
    assert all("-p managed:=true" in ln for ln in started[:2])


@pytest.mark.graph
def test_launch_with_a_missing_model_is_one_line_naming_perceptions_configure(tmp_path):
    missing = tmp_path / "nope.pt"
    run = subprocess.run(CROPROW + ["launch", "robot", "--ros-args", "-p", f"model_path:={missing}"],
                         capture_output=True, text=True, timeout=240, env=graph_environment())
    assert run.returncode == 2, run.stdout[-3000:] + run.stderr
    assert run.stderr.splitlines() == [f"croprow: lifecycle: perception configure failed (it is unconfigured): "
                                       f"model file not found: {missing}; no node was left up"], run.stderr
    assert "configured: " not in run.stdout, "the controller was configured"
    assert "Traceback" not in run.stdout


@pytest.mark.slow
def test_dds_env_prints_the_profile_for_a_camera_driver():
    out = subprocess.run(CROPROW + ["dds", "env"], capture_output=True, text=True, timeout=60, check=True).stdout
    exports = dict(line.removeprefix("export ").split("=", 1) for line in out.strip().splitlines())
    assert Path(exports["FASTRTPS_DEFAULT_PROFILES_FILE"]).is_file()
    assert exports["FASTDDS_DEFAULT_PROFILES_FILE"] == exports["FASTRTPS_DEFAULT_PROFILES_FILE"]
    assert "<segment_size>8388608</segment_size>" in Path(exports["FASTRTPS_DEFAULT_PROFILES_FILE"]).read_text()
    # what a shell does with it: the same settings croprow's own nodes get
    shell = subprocess.run(["sh", "-c", f'eval "$({" ".join(CROPROW)} dds env)"; echo $FASTDDS_DEFAULT_PROFILES_FILE'],
                           capture_output=True, text=True, timeout=60, check=True).stdout.strip()
    assert shell == graph_environment("loopback", base={})["FASTDDS_DEFAULT_PROFILES_FILE"]


@pytest.mark.graph
def test_topic_list_and_echo_decode_the_line():
    with Probe("croprow_test_talker") as probe:
        pub = probe.node.create_publisher(line_message_type(), names.LINE, qos.RESULT)
        line = CropRowLine(5, 6, "cam", 640, 360, True, 300.0, 340.0, 0.9, False, 12.0)
        stop = []

        def talk():
            while not stop:
                pub.publish(encode_line(line))
                time.sleep(0.05)

        import threading
        t = threading.Thread(target=talk, daemon=True)
        t.start()
        try:
            # --wait 5: discovery on a loaded 2-core machine took longer than 2 s (+ up to 6 s settling)
            listed = subprocess.run(CROPROW + ["topic", "list", "--wait", "5"], capture_output=True, text=True,
                                    timeout=60, env=graph_environment())
            assert f"{names.LINE} [{LINE_TYPE}]" in listed.stdout, listed.stderr
            echoed = subprocess.run(CROPROW + ["topic", "echo", names.LINE, "--once", "--reliable"],
                                    capture_output=True, text=True, timeout=60, env=graph_environment())
            rec = json.loads(echoed.stdout.strip().splitlines()[-1])
            assert rec["found"] and rec["lx1"] == 300.0 and rec["confidence"] == 0.9
            assert rec["theta_deg"] == pytest.approx(6.34, abs=0.01)
            as_csv = subprocess.run(CROPROW + ["topic", "echo", names.LINE, "--messages", "2", "--csv"],
                                    capture_output=True, text=True, timeout=60, env=graph_environment())
            rows = as_csv.stdout.strip().splitlines()
            assert rows[0] == ",".join(RECORD_FIELDS) and len(rows) == 3  # the one record format
        finally:
            stop.append(1)
            t.join()


@pytest.mark.graph
def test_echo_of_a_missing_topic_says_what_is_there():
    res = subprocess.run(CROPROW + ["topic", "echo", "/no/such/topic", "--wait", "1"], capture_output=True,
                         text=True, timeout=60, env=graph_environment())
    assert res.returncode != 0 and "not found" in res.stderr


@pytest.mark.graph
def test_launch_replay_answers_every_frame_of_a_compressed_bag():
    """The user's path for a field recording: the launcher sets perception's input from the bag and
    replays the camera and odometry (bags/sim_run also holds recorded lines and cmd_vel)."""
    bag = Path(__file__).resolve().parents[1] / "bags" / "sim_run"
    with Probe("croprow_test_launch_replay") as probe:
        lines = probe.record(line_message_type(), names.LINE, qos.RESULT)
        cmds = probe.record(TwistStamped, names.CMD_VEL, qos.CMD_VEL)
        # a third of the bag's 30 Hz: perception drops the oldest frame by design when a busy machine
        # cannot keep up, and this test is about the path, not the speed
        proc = subprocess.run(CROPROW + ["launch", "replay", str(bag), "--speed", "0.3"], capture_output=True,
                              text=True, timeout=240, env=graph_environment())
        time.sleep(0.5)
    assert proc.returncode == 0, proc.stdout[-3000:]
    # 119 images + 120 camera_info + 119 odometry; not the bag's lines, cmd_vel, ground truth or /clock
    assert "published 358 messages" in proc.stdout
    assert ("replay: skipped 4 topic(s) croprow does not replay: /clock, /cmd_vel, /croprow/line, "
            "/croprow/sim/ground_truth") in proc.stdout
    assert "[launch] replay finished; stopping the graph" in proc.stdout
    stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for _, m in lines}
    # one line per frame, never two; CI once answered 112 of 119 (frames dropped while a busy machine's
    # executor or the probe's discovery lagged), which is this design's live behaviour, not a broken path
    assert len(stamps) == len(lines) and 0.85 * 119 <= len(lines) <= 119, (len(stamps), len(lines))
    assert all(m.twist.linear.x == 0 for _, m in cmds), "replay starts the controller disarmed"


@pytest.mark.parametrize("image_topic", [None, "/camera/camera/color/image_raw"])
@pytest.mark.graph
def test_launch_replay_of_a_real_bag_wires_the_graph_to_its_topics(image_topic):
    """bags/husky_d435i holds what a D435i on a Husky records: the launcher gives perception the colour
    JPEG stream (or --image-topic's), its camera_info and the EKF's odometry, the controller that odometry,
    and both nodes run on the bag's /clock; every frame is answered with its own stamp."""
    from croprow_msgs_py.bags import decode, open_reader, typestore

    bag = Path(__file__).resolve().parents[1] / "bags" / "husky_d435i"
    flags = ["--image-topic", image_topic] if image_topic else []
    with Probe("croprow_test_launch_real_replay") as probe:
        lines = probe.record(line_message_type(), names.LINE, qos.RESULT)
        cmds = probe.record(TwistStamped, names.CMD_VEL, qos.CMD_VEL)
        proc = subprocess.run(CROPROW + ["launch", "replay", str(bag), "--speed", "0.5", *flags], capture_output=True,
                              text=True, timeout=240, env=graph_environment())
        time.sleep(0.5)
    assert proc.returncode == 0, proc.stdout[-3000:]
    started = {ln.split("]")[1].split()[1]: ln for ln in proc.stdout.splitlines() if ln.startswith("[launch] started")}
    image = image_topic or "/camera/camera/color/image_raw/compressed"
    assert (f"-p image_topic:={image} -p compressed:={'false' if image_topic else 'true'} "
            "-p camera_info_topic:=/camera/camera/color/camera_info "
            "-p odom_topic:=/a200_0000/platform/odom/filtered") in started["perception"]
    assert "use_sim_time:=true" in started["perception"] and "use_sim_time:=true" in started["controller"]
    assert "/croprow/line + /a200_0000/platform/odom/filtered → /cmd_vel" in proc.stdout  # the controller's topics
    # the ground geometry is the bag's camera_info (the sim's D435i-like colour stream), not the fov defaults
    assert "ground geometry from camera_info: 320x180, fx 232.8, fy 234.5" in proc.stdout, proc.stdout[-3000:]
    assert "published 624 messages" in proc.stdout  # 12 frames + 12 camera_info + 2 × 100 odometry + 400 IMU
    stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for _, m in lines}
    reader, store = open_reader(bag), typestore()
    frames = {(m.header.stamp.sec, m.header.stamp.nanosec) for m in (
        decode(store, d, c.msgtype) for c, _, d in reader.messages() if c.topic == image)}
    reader.close()
    assert len(frames) == 12
    # perception's own count at shutdown: every frame (or all but two) answered; the probe may join late on a
    # busy machine (CI once heard only the last 3 lines), so what it heard is held to one line per frame
    answered = re.search(r"(\d+) camera frames: (\d+) lines published", proc.stdout)
    assert answered and 10 <= int(answered[2]) <= int(answered[1]) <= 12, proc.stdout[-3000:]
    assert stamps <= frames and len(stamps) == len(lines) >= 1, sorted(stamps)
    assert sum(decode_line(m).found for _, m in lines) >= len(lines) - 1  # a drive along a row
    assert all(m.twist.linear.x == 0 for _, m in cmds), "replay starts the controller disarmed"
