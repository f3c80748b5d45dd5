"""Robustness as seen from outside: hostile lines on the graph, live parameter updates, a perception
worker that survives an unexpected error."""
import math
import time

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import TwistStamped
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters

from croprow_bringup.session import GraphSession, node
from croprow_msgs_py import names, qos
from croprow_msgs_py.line import CropRowLine
from croprow_msgs_py.line_msg import encode_line, line_message_type

pytestmark = [pytest.mark.graph]


@pytest.fixture(scope="module")
def controller():
    with GraphSession([node("controller", ["-p", "armed_on_start:=true"])]) as session:
        probe = session.probe("croprow_test_robustness")
        cmds = probe.record(TwistStamped, names.CMD_VEL, qos.CMD_VEL)
        pub = probe.node.create_publisher(line_message_type(), names.LINE, qos.RESULT)
        session.wait_until(lambda: pub.get_subscription_count() > 0 and len(cmds) > 0, 60,
                           "the controller (it publishes zero velocity while waiting for a line)")
        yield session, probe, pub, cmds


def _stream(probe, pub, make_msg, seconds: float, rate: float = 20.0) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        now = probe.node.get_clock().now().to_msg()
        pub.publish(make_msg(now.sec, now.nanosec))
        time.sleep(1 / rate)


def _line(sec, nsec, lx1=300.0, lx2=330.0, conf=0.8, offset=0.05):
    """A line as perception publishes it: image line and ground curve (the default law steers by the curve)."""
    return encode_line(CropRowLine(sec, nsec, names.CAMERA_OPTICAL_FRAME, 640, 360, True, lx1, lx2, conf,
                                   row_offset_m=offset, row_heading_rad=0.02, row_curvature=0.01,
                                   curve_confidence=0.9, curve_near_m=1.2, curve_far_m=7.0))


def _undetected(msg):
    """Fields that contradict one another: a fitted curve on a line with no row detected."""
    msg.detected = False
    return msg


HOSTILE = {
    "NaN position": lambda s, n: _line(s, n, lx1=math.nan),
    "infinite confidence": lambda s, n: _line(s, n, conf=math.inf),
    "x = 1e30": lambda s, n: _line(s, n, lx1=1e30, lx2=1e30),
    "x = 5000 on 640 px": lambda s, n: _line(s, n, lx2=5000.0),
    "confidence 7": lambda s, n: _line(s, n, conf=7.0),
    "stamped 1 h ahead": lambda s, n: _line(s + 3600, n),
    "row 50 m to the side": lambda s, n: _line(s, n, offset=50.0),
    "a curve without a row": lambda s, n: _undetected(_line(s, n)),
}


def _moving(cmds, since: float) -> list:
    return [m for t, m in cmds if t > since and (m.twist.linear.x != 0 or m.twist.angular.z != 0)]


@pytest.mark.parametrize("kind", list(HOSTILE))
def test_hostile_lines_never_move_the_armed_robot(controller, kind):
    session, probe, pub, cmds = controller
    # control: plausible lines do move it (so the assertion below can fail)
    start = time.monotonic()
    _stream(probe, pub, _line, 0.8)
    session.wait_until(lambda: len(_moving(cmds, start)) > 3, 10, "moving commands for plausible lines")
    # hostile lines right after following: the robot stops at once and stays stopped
    hostile_start = time.monotonic()
    _stream(probe, pub, HOSTILE[kind], 1.0)
    time.sleep(0.3)
    after = [(t, m) for t, m in cmds if t > hostile_start + 0.1]  # the one command in flight may still move
    assert len(after) >= 10, "the controller answers every line (and its watchdog) with a command"
    assert not _moving(cmds, hostile_start + 0.1), f"{kind}: {len(_moving(cmds, hostile_start + 0.1))} moving"
    session.check()


def test_armed_controller_publishes_at_least_10_hz_when_lines_come_at_5_hz(controller):
    """Clearpath's twist_mux drops an external cmd_vel after 0.5 s: the last command is held at ≥ 10 Hz."""
    session, probe, pub, cmds = controller
    _stream(probe, pub, _line, 1.0, rate=5.0)  # the law settles (acceleration limit)
    start = time.monotonic()
    _stream(probe, pub, _line, 4.0, rate=5.0)
    window = [(t, m) for t, m in cmds if start + 0.3 < t < start + 3.8]
    times = np.array([t for t, _ in window])
    assert len(times) / 3.5 >= 10, f"{len(times) / 3.5:.1f} Hz of cmd_vel for 5 Hz lines"
    assert np.max(np.diff(times)) < 0.3, f"a {np.max(np.diff(times)):.2f} s gap in cmd_vel (twist_mux: 0.5 s)"
    assert all(m.twist.linear.x > 0 for _, m in window), "the held command still drives"
    # lines stop: the held command ends with the stale limit (0.5 s), then zero at ≥ 10 Hz
    last = time.monotonic()
    time.sleep(1.5)
    moving = [t for t, m in cmds if t > last and m.twist.linear.x != 0]
    assert not moving or max(moving) - last < 0.5 + 0.2, "the held command outlived the stale limit"
    zeros = [t for t, m in cmds if t > last + 0.8 and m.twist.linear.x == 0 and m.twist.angular.z == 0]
    assert len(zeros) >= 5, "zero velocity goes on while armed"
    session.check()


def _call(probe, srv_type, name, request, timeout=10.0):
    client = probe.node.create_client(srv_type, name)
    assert client.wait_for_service(timeout_sec=timeout), f"{name} not available"
    future = client.call_async(request)
    end = time.monotonic() + timeout
    while not future.done() and time.monotonic() < end:
        time.sleep(0.02)
    assert future.done(), f"{name} did not answer"
    return future.result()


def _param(name, value):
    if isinstance(value, str):
        v = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    else:
        v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
    return ParameterMsg(name=name, value=v)


def test_parameters_are_applied_live_or_refused_never_ignored(controller):
    """What `ros2 param set croprow_controller …` does, over the node's parameter services."""
    _, probe, _, _ = controller
    base = f"/{names.CONTROLLER_NODE}"
    results = _call(probe, SetParameters, f"{base}/set_parameters", SetParameters.Request(parameters=[
        _param("alpha", 2.0)])).results
    assert results[0].successful, results[0].reason
    refused = _call(probe, SetParameters, f"{base}/set_parameters", SetParameters.Request(parameters=[
        _param("max_angular_radps", -1.0), _param("line_topic", "/elsewhere")])).results
    assert not refused[0].successful and "max_angular_radps" in refused[0].reason
    assert not refused[1].successful and "read-only" in refused[1].reason.lower()
    got = _call(probe, GetParameters, f"{base}/get_parameters",
                GetParameters.Request(names=["alpha", "max_angular_radps", "line_topic"])).values
    assert [got[0].double_value, got[1].double_value, got[2].string_value] == [2.0, 1.0, names.LINE]


def test_croprow_param_sets_gets_and_reports_a_refusal(controller, python):
    """The same from the command line, for users without ros2cli."""
    import subprocess

    from croprow_bringup.dds import graph_environment

    def croprow(*argv):
        return subprocess.run([python, "-m", "croprow_bringup.cli", "param", *argv], capture_output=True, text=True,
                              timeout=60, env=graph_environment())

    assert croprow("set", names.CONTROLLER_NODE, "k_offset", "2").returncode == 0  # 2 means 2.0 for a double
    got = croprow("get", names.CONTROLLER_NODE, "k_offset")
    assert got.returncode == 0 and got.stdout.strip() == "2.0"
    refused = croprow("set", names.CONTROLLER_NODE, "law", "magic")
    assert refused.returncode == 2 and "croprow: /croprow_controller refused law = magic" in refused.stderr
    assert "law (one of paper, curve, pursuit)" in refused.stderr
    listed = croprow("list", names.CONTROLLER_NODE)
    assert "k_offset: 2.0" in listed.stdout and "law: curve" in listed.stdout
    missing = croprow("get", "no_such_node", "x")
    assert missing.returncode == 2 and "not available" in missing.stderr


def test_a_parameter_given_by_its_earlier_name_is_refused_with_its_name_now():
    """A parameter file or -p from before the names carried units does not start the node with the default
    in silence: the start is refused, naming the new name (a lifecycle manager sees configure fail)."""
    from croprow_control.node import ControllerNode
    from croprow_msgs_py.config import build
    from croprow_msgs_py.errors import ConfigError, StartupError
    from croprow_sim.node import SimSettings

    with pytest.raises(ConfigError, match="start_x is now start_x_m"):
        build(SimSettings, {"start_x": 1.0})
    for args, new in ((["-p", "linear_speed:=0.3"], "linear_speed_mps"),
                      (["-p", "mission.turn_out:=1.0"], "mission.turn_out_m")):
        rclpy.init(args=["croprow_controller", "--ros-args", *args])
        try:
            with pytest.raises(StartupError, match=f"is now {new}"):
                ControllerNode()
        finally:
            rclpy.shutdown()


def test_live_parameters_reach_the_law_the_triangle_scan_the_colour_lift_and_the_network():
    from rclpy.parameter import Parameter

    from croprow_control.node import ControllerNode
    from croprow_perception.ros.node import PerceptionNode

    rclpy.init()
    try:
        ctl = ControllerNode()
        changed = ctl.set_parameters([Parameter("alpha", value=2.0), Parameter("stale_timeout_s", value=0.3)])
        assert changed[0].successful
        assert ctl.law.p.alpha == 2.0 and ctl.safety.p.stale_timeout_s == 0.3
        bad = ctl.set_parameters([Parameter("max_linear_accel_mps2", value=0.0)])[0]
        assert not bad.successful and "max_linear_accel_mps2" in bad.reason and ctl.law.p.max_linear_accel_mps2 == 1.0
        ctl.destroy_node()
        per = PerceptionNode()
        assert per.set_parameters([Parameter("tsm.refine", value=False)])[0].successful
        assert per.detector.tsm.refine is False
        bad = per.set_parameters([Parameter("tsm.begin", value=0.9)])[0]  # B must stay left of C
        assert not bad.successful and "begin" in bad.reason and per.detector.tsm.begin == pytest.approx(190 / 512)
        assert per.set_parameters([Parameter("colour.floor", value=0.0)])[0].successful
        assert per.detector.colour.floor == 0.0
        bad = per.set_parameters([Parameter("colour.floor", value=-0.1)])[0]
        assert not bad.successful and per.detector.colour.floor == 0.0
        assert per.detector.network.flip_average is False  # off by default
        assert per.set_parameters([Parameter("network.flip_average", value=True)])[0].successful
        assert per.detector.network.flip_average is True
        assert per.detector.network.flip_below == 0.0  # no mirror pass by default
        assert per.set_parameters([Parameter("network.flip_below", value=0.8)])[0].successful
        assert per.detector.network.flip_below == 0.8
        bad = per.set_parameters([Parameter("network.flip_below", value=1.5)])[0]  # a confidence is 0 … 1
        assert not bad.successful and "flip_below" in bad.reason and per.detector.network.flip_below == 0.8
        per.close()
        per.destroy_node()
    finally:
        rclpy.shutdown()


@pytest.mark.parametrize("stage", ["prepare", "locate"])  # the decoding stage and the network's
def test_perception_worker_survives_an_unexpected_error(fixtures, stage):
    import cv2

    from croprow_msgs_py.image_conv import numpy_to_image
    from croprow_perception.ros.node import PerceptionNode

    rclpy.init()
    try:
        per = PerceptionNode()
        real = getattr(per.detector, stage)
        calls = []

        def flaky(*args):
            calls.append(1)
            if len(calls) == 1:
                raise RuntimeError("simulated failure inside the detector")
            return real(*args)

        setattr(per.detector, stage, flaky)
        frame = cv2.resize(cv2.imread(str(fixtures / "field" / "image" / "60.jpg")), (320, 180))
        for i in range(3):
            per.slot.put(numpy_to_image(np.ascontiguousarray(frame[..., ::-1]), "rgb8"))
            end = time.monotonic() + 20
            while len(calls) <= i and time.monotonic() < end:
                time.sleep(0.02)
            time.sleep(0.3)
        counts = per.frame_counts()
        assert per.workers_alive() and (counts["failed"], counts["published"]) == (1, 2)
        assert "simulated failure" in per.last_error
        per.close()
        per.destroy_node()
    finally:
        rclpy.shutdown()


def test_perception_counts_and_skips_bad_frames_and_answers_the_next_good_one(fixtures):
    import cv2
    from sensor_msgs.msg import CompressedImage, Image

    from croprow_msgs_py.image_conv import numpy_to_image
    from croprow_perception.ros.node import PerceptionNode

    rclpy.init()
    try:
        per = PerceptionNode()
        frame = cv2.resize(cv2.imread(str(fixtures / "field" / "image" / "60.jpg")), (320, 180))
        bad = [CompressedImage(format="jpeg", data=b"definitely not a jpeg"),
               Image(height=4, width=4, encoding="rgb8", step=12, data=bytes(48)),  # too small to use
               Image(height=180, width=320, encoding="rgb8", step=960, data=bytes(10))]  # data shorter than said
        for msg in bad:
            per.slot.put(msg)
            end = time.monotonic() + 20
            while sum(per.frame_counts()[k] for k in ("bad", "failed")) <= bad.index(msg) and time.monotonic() < end:
                time.sleep(0.02)
        per.slot.put(numpy_to_image(np.ascontiguousarray(frame[..., ::-1]), "rgb8"))
        end = time.monotonic() + 30
        while per.frame_counts()["published"] < 1 and time.monotonic() < end:
            time.sleep(0.02)
        # each refused with its reason by the decoding stage, none an unexpected error
        counts = per.frame_counts()
        assert (counts["bad"], counts["failed"], counts["published"]) == (3, 0, 1)
        assert "does not match" in per.last_error and per.workers_alive()
        per.close()
        per.destroy_node()
    finally:
        rclpy.shutdown()


def test_perception_says_when_its_frames_carry_no_colour(fixtures):
    import cv2

    from croprow_msgs_py import diagnostics
    from croprow_msgs_py.image_conv import numpy_to_image
    from croprow_perception.evaluation.corruptions import parse
    from croprow_perception.ros.node import COLOURLESS_MESSAGE, PerceptionNode

    rclpy.init()
    try:
        per = PerceptionNode()
        bgr = cv2.resize(cv2.imread(str(fixtures / "field" / "image" / "60.jpg")), (320, 180))

        def feed(image, encoding: str) -> dict:
            """One frame through the node, then its diagnostics' values."""
            seen = per.frame_counts()["published"]
            per.slot.put(numpy_to_image(image, encoding))
            end = time.monotonic() + 20
            while per.frame_counts()["published"] <= seen and time.monotonic() < end:
                time.sleep(0.02)
            return {kv.key: kv.value for kv in per.diagnostics().status[0].values}

        grey = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
        for _ in range(3):
            values = feed(grey, "mono8")
        status = per.diagnostics().status[0]
        assert values["colourless_frames"] == "3"
        assert values["pale_frames"] == "0"  # a grey frame is counted once, as colourless
        # the network's thread count: the configured two, chosen by the node (no trial of one after 3 passes)
        assert per.detector.thread_chooser.most == 2 and values["network_threads"] == "2"
        assert values["flip_average"] == "False"  # how the network runs, as `croprow topic echo` shows it
        assert values["flip_below"] == "0.000" and values["mirrored_frames"] == "0"  # grey frames: no line, one pass
        assert status.level == diagnostics.WARN and status.message == COLOURLESS_MESSAGE
        # a colour frame paler than the training frames: its colour scaled up (colour.py), and counted
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        values = feed(parse("saturation:0.3")(rgb), "rgb8")  # (at 0.1 it counts as colourless)
        assert values["pale_frames"] == "1" and values["colourless_frames"] == "3"
        # a frame under a yellow cast: its blue raised to CRDLD's (colour.blue_floor, on by default), and counted
        values = feed(parse("white-balance:1.4/1/0.6")(rgb), "rgb8")
        assert values["blue_frames"] == "1" and values["pale_frames"] == "1"
        per.close()
        per.destroy_node()
    finally:
        rclpy.shutdown()
