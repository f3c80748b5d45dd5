"""Stops seen from outside: the controller in its own process over DDS, a probe in this one that publishes
lines, the e-stop and ~/enable calls and records cmd_vel (docs/user/stopping.md)."""
from __future__ import annotations

import subprocess
import sys
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from graph_helpers import diagnostic_status, drive_until_moving, first_zero, is_zero, moving, stream_lines
from std_msgs.msg import Bool
from std_srvs.srv import SetBool

from croprow_bringup.dds import graph_environment
from croprow_bringup.session import GraphSession, node
from croprow_msgs_py import names, qos
from croprow_msgs_py.line_msg import line_message_type
from croprow_msgs_py.mission_msg import decode_mission, mission_message_type

pytestmark = [pytest.mark.graph]

ENABLE = f"/{names.CONTROLLER_NODE}/enable"


def _call(probe, request: bool, timeout: float = 20.0) -> SetBool.Response:
    client = probe.node.create_client(SetBool, ENABLE)
    assert client.wait_for_service(timeout_sec=timeout), f"{ENABLE} not available"
    future = client.call_async(SetBool.Request(data=request))
    end = time.monotonic() + timeout
    while not future.done() and time.monotonic() < end:
        time.sleep(0.02)
    assert future.done(), f"{ENABLE} did not answer"
    return future.result()


def _croprow(*argv) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "croprow_bringup.cli", *argv], capture_output=True, text=True,
                          timeout=60, env=graph_environment())


@pytest.fixture(scope="module")
def controller():
    """An armed controller with the default re-arm latch (2 s) and the default e-stop topic."""
    with GraphSession([node("controller", ["-p", "armed_on_start:=true"])]) as session:
        probe = session.probe("croprow_test_stops")
        cmds = probe.record(TwistStamped, names.CMD_VEL, qos.CMD_VEL)
        diags = probe.record(DiagnosticArray, names.DIAGNOSTICS, qos.RESULT)
        mission = probe.record(mission_message_type(), names.MISSION, qos.LATCHED)
        pub = probe.node.create_publisher(line_message_type(), names.LINE, qos.RESULT)
        estop = probe.node.create_publisher(Bool, "/" + names.ESTOP, qos.RESULT)  # reliable, as a test bench's
        session.wait_until(lambda: pub.get_subscription_count() > 0 and estop.get_subscription_count() > 0
                           and len(cmds) > 0, 60, "the controller (zero velocity while it waits for a line)")
        yield session, probe, pub, estop, cmds, diags, mission


def _armed(session, probe) -> None:
    answer = _call(probe, True)
    assert answer.success, answer.message


def test_disarm_publishes_zero_and_nothing_moves_until_armed(controller):
    session, probe, pub, _, cmds, diags, _ = controller
    _armed(session, probe)
    drive_until_moving(session, probe, pub, cmds)
    called = time.monotonic()
    assert _call(probe, False).success
    probe.wait_for(lambda: any(t > called and is_zero(m) for t, m in list(cmds)), 10, "a zero after disarm")
    stream_lines(probe, pub, 1.0)
    assert not moving(cmds, first_zero(cmds, called)), "a disarmed controller drove"
    # disarming a disarmed controller still sends a zero (the button an operator presses twice), here from
    # the command line
    again = time.monotonic()
    done = _croprow("disarm")
    assert done.returncode == 0 and "disarmed" in done.stderr, done.stderr
    probe.wait_for(lambda: any(t > again and is_zero(m) for t, m in list(cmds)), 10, "a zero after a second disarm")
    probe.wait_for(lambda: diags and diags[-1][0] > again and diagnostic_status(diags)["armed"] == "False", 10,
                   "diagnostics")
    assert diagnostic_status(diags)["stop_reason"] == "DISARMED"
    _armed(session, probe)
    drive_until_moving(session, probe, pub, cmds)
    session.check()


def test_estop_stops_at_once_refuses_arming_and_needs_a_new_arm(controller):
    session, probe, pub, estop, cmds, diags, mission = controller
    _armed(session, probe)
    drive_until_moving(session, probe, pub, cmds)
    pressed = time.monotonic()
    estop.publish(Bool(data=True))
    probe.wait_for(lambda: any(t > pressed and is_zero(m) for t, m in list(cmds)), 10, "a zero after the e-stop")
    for _ in range(4):  # held: the platform repeats it, lines keep coming
        estop.publish(Bool(data=True))
        stream_lines(probe, pub, 0.25)
    stopped = first_zero(cmds, pressed)
    assert not moving(cmds, stopped), "the robot drove with the e-stop pressed"
    refused = _call(probe, True)
    assert not refused.success and "emergency stop" in refused.message, refused
    cli = _croprow("arm")
    assert cli.returncode == 2 and cli.stderr.startswith("croprow: /croprow_controller did not arm: refused: the "
                                                         "emergency stop is pressed"), cli.stderr
    probe.wait_for(lambda: diags and diags[-1][0] > pressed + 1.1, 10, "diagnostics while pressed")
    st = diagnostic_status(diags)
    assert st["stop_reason"] == "ESTOP" and st["estop"] == "pressed" and st["armed"] == "False", st
    assert "emergency stop" in st["message"]
    released = time.monotonic()
    estop.publish(Bool(data=False))
    stream_lines(probe, pub, 1.0)
    assert not moving(cmds, stopped), "the robot drove on its own after the e-stop was released"
    assert decode_mission(mission[-1][1])["armed"] is False
    _armed(session, probe)
    drive_until_moving(session, probe, pub, cmds)
    assert moving(cmds, released)
    assert "stopping: emergency stop pressed" in session.log.text()
    session.check()


def test_a_short_outage_resumes_on_its_own(controller):
    session, probe, pub, _, cmds, _, _ = controller
    _armed(session, probe)
    drive_until_moving(session, probe, pub, cmds)
    gap = time.monotonic()
    time.sleep(1.0)  # stale after 0.5 s: a stop of ~0.5 s, under rearm_after_s (2 s)
    assert any(t > gap and is_zero(m) for t, m in list(cmds)), "no zero while the line was gone"
    back = time.monotonic()
    stream_lines(probe, pub, 2.0)
    assert moving(cmds, back), "the robot did not resume after a short outage"
    session.check()


def test_after_a_5_s_camera_outage_the_robot_stays_stopped_until_armed_again(controller):
    session, probe, pub, _, cmds, diags, _ = controller
    _armed(session, probe)
    drive_until_moving(session, probe, pub, cmds)
    gap = time.monotonic()
    time.sleep(5.0)
    back = time.monotonic()
    stream_lines(probe, pub, 3.0)
    # the held command ends with the stale limit (0.5 s); nothing moves after it, nor when the line is back
    assert not moving(cmds, gap + 1.0), f"{len(moving(cmds, gap + 1.0))} moving commands after the outage"
    probe.wait_for(lambda: diags and diags[-1][0] > back + 1.1, 10, "diagnostics after the outage")
    st = diagnostic_status(diags)
    assert st["stop_reason"] == "LATCHED" and st["armed"] == "False" and "arm again" in st["message"], st
    assert "stopping: latched after a long outage" in session.log.text()
    armed = time.monotonic()
    _armed(session, probe)
    stream_lines(probe, pub, 2.0)
    assert moving(cmds, armed), "the robot did not drive after it was armed again"
    session.check()


def test_rearm_after_s_is_live_and_validated_and_the_estop_topic_resolves_in_the_namespace():
    import rclpy
    from rclpy.parameter import Parameter

    from croprow_control.node import ControllerNode

    rclpy.init()
    try:
        ctl = ControllerNode()
        assert ctl.set_parameters([Parameter("rearm_after_s", value=0.5)])[0].successful
        assert ctl.safety.p.rearm_after_s == 0.5
        for bad in (-1.0, float("nan")):
            refused = ctl.set_parameters([Parameter("rearm_after_s", value=bad)])[0]
            assert not refused.successful and ctl.safety.p.rearm_after_s == 0.5
        assert ctl.resolve_topic_name(ctl.params["node"].estop_topic) == "/platform/emergency_stop"
        ctl.destroy_node()
    finally:
        rclpy.shutdown()
