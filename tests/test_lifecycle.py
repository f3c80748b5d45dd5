"""The managed nodes driven as a lifecycle manager drives them: the controller (or perception) in its own
process with ``managed:=true``, this process calling lifecycle_msgs ChangeState and GetState, sending lines
(or camera frames) and recording cmd_vel (or lines)."""
from __future__ import annotations

import time

import pytest
from geometry_msgs.msg import TwistStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.node import NodeNameNonExistentError
from sensor_msgs.msg import Image
from std_srvs.srv import SetBool
from test_graph import _field_frame, _publish
from test_stops import _drive, _first_zero, _moving, _stream, _zero

from croprow_bringup.session import GraphSession, node
from croprow_msgs_py import names, qos
from croprow_msgs_py.line_msg import line_message_type
from croprow_msgs_py.mission_msg import decode_mission, mission_message_type

pytestmark = [pytest.mark.graph]

NODE = f"/{names.CONTROLLER_NODE}"


PERCEPTION = f"/{names.PERCEPTION_NODE}"


def _service(probe, srv_type, name: str, request, timeout: float = 60.0, resend_s: float | None = None):
    """The answer of service ``name``. ``resend_s``: ask again after that
    long without an answer (an idempotent request: right after discovery the server's answer can go to a
    reply reader it does not know yet, and is lost)."""
    client = probe.node.create_client(srv_type, name)
    assert client.wait_for_service(timeout_sec=timeout), f"{name} not available"
    end = time.monotonic() + timeout
    while True:
        future = client.call_async(request)
        wait = min(resend_s or timeout, end - time.monotonic())
        try:
            probe.wait_for(future.done, max(wait, 0.1), f"an answer from {name}")
            return future.result()
        except AssertionError:
            if resend_s is None or time.monotonic() >= end:
                raise


def _state(probe, node_name: str = NODE) -> str:
    return _service(probe, GetState, f"{node_name}/get_state", GetState.Request(), resend_s=5.0).current_state.label


def _change(probe, transition: int, node_name: str = NODE) -> bool:
    request = ChangeState.Request(transition=Transition(id=transition))
    return _service(probe, ChangeState, f"{node_name}/change_state", request).success


def _services_of(probe, node_name: str) -> list[str]:
    """The services of ``node_name`` once its lifecycle services are seen (the graph lags on a busy machine)."""
    found: list[str] = []

    def seen() -> bool:
        try:
            found[:] = [name for name, _ in probe.node.get_service_names_and_types_by_node(node_name, "/")]
        except NodeNameNonExistentError:
            return False
        return f"/{node_name}/get_state" in found

    probe.wait_for(seen, 30, f"the services of {node_name} in the graph")
    return found


def _enable(probe, data: bool) -> SetBool.Response:
    return _service(probe, SetBool, f"{NODE}/enable", SetBool.Request(data=data))


def _graph(*ros_args: str):
    session = GraphSession([node("controller", ["-p", "managed:=true", *ros_args])]).start()
    probe = session.probe("croprow_test_lifecycle")
    cmds = probe.record(TwistStamped, names.CMD_VEL, qos.CMD_VEL)
    mission = probe.record(mission_message_type(), names.MISSION, qos.LATCHED)
    lines = probe.node.create_publisher(line_message_type(), names.LINE, qos.RESULT)
    return session, probe, cmds, mission, lines


def _armed(mission) -> bool:
    return bool(mission) and decode_mission(mission[-1][1])["armed"]


def test_configure_activate_deactivate_cleanup_shutdown():
    session, probe, cmds, mission, lines = _graph()
    try:
        assert _state(probe) == "unconfigured"
        # unconfigured: no topics and no arming service yet
        services = _services_of(probe, names.CONTROLLER_NODE)
        assert f"{NODE}/enable" not in services
        assert _change(probe, Transition.TRANSITION_CONFIGURE) and _state(probe) == "inactive"
        refused = _enable(probe, True)
        assert not refused.success and "inactive" in refused.message, refused

        assert _change(probe, Transition.TRANSITION_ACTIVATE) and _state(probe) == "active"
        probe.wait_for(lambda: mission, 10, "the mission state")
        _stream(probe, lines, 1.0)
        assert not _armed(mission) and not _moving(cmds, 0.0), "activate armed without armed_on_start"
        assert _enable(probe, True).success
        session.wait_until(lambda: lines.get_subscription_count() > 0, 30, "the controller's line subscription")
        _drive(session, probe, lines, cmds)

        asked = time.monotonic()
        assert _change(probe, Transition.TRANSITION_DEACTIVATE) and _state(probe) == "inactive"
        probe.wait_for(lambda: any(t > asked and _zero(m) for t, m in list(cmds)), 10, "a zero on deactivate")
        _stream(probe, lines, 1.0)
        assert not _moving(cmds, _first_zero(cmds, asked)), "an inactive controller drove"
        probe.wait_for(lambda: not _armed(mission), 10, "disarmed in the mission state")
        assert decode_mission(mission[-1][1])["stop_reason"] == "DISARMED"
        assert not _enable(probe, True).success

        # active again: armed only by a new ~/enable
        assert _change(probe, Transition.TRANSITION_ACTIVATE)
        again = time.monotonic()
        _stream(probe, lines, 1.0)
        assert not _moving(cmds, again), "re-activation armed the controller"
        assert _change(probe, Transition.TRANSITION_DEACTIVATE)

        assert _change(probe, Transition.TRANSITION_CLEANUP) and _state(probe) == "unconfigured"
        assert _change(probe, Transition.TRANSITION_CONFIGURE) and _state(probe) == "inactive"
        assert _change(probe, Transition.TRANSITION_INACTIVE_SHUTDOWN) and _state(probe) == "finalized"
        session.check()
        assert "deactivate failed" not in session.log.text() and "Traceback" not in session.log.text()
    finally:
        session.stop()


def test_armed_on_start_arms_on_activate_and_shutdown_from_active_stops():
    session, probe, cmds, mission, lines = _graph("-p", "armed_on_start:=true")
    try:
        assert _change(probe, Transition.TRANSITION_CONFIGURE)
        _stream(probe, lines, 0.5)
        assert not _armed(mission) and not _moving(cmds, 0.0), "an inactive controller armed"
        assert _change(probe, Transition.TRANSITION_ACTIVATE)
        probe.wait_for(lambda: _armed(mission), 10, "armed on activate")
        session.wait_until(lambda: lines.get_subscription_count() > 0, 30, "the controller's line subscription")
        _drive(session, probe, lines, cmds)
        asked = time.monotonic()
        assert _change(probe, Transition.TRANSITION_ACTIVE_SHUTDOWN) and _state(probe) == "finalized"
        probe.wait_for(lambda: any(t > asked and _zero(m) for t, m in list(cmds)), 10, "a zero on shutdown")
        _stream(probe, lines, 1.0)
        assert not _moving(cmds, _first_zero(cmds, asked)), "a finalized controller drove"
        session.check()
    finally:
        session.stop()


def test_perception_answers_frames_only_while_active(fixtures):
    with GraphSession([node("perception", ["-p", "managed:=true", "-p", "threads:=1"])]) as session:
        probe = session.probe("croprow_test_lifecycle_perception")
        lines = probe.record(line_message_type(), names.LINE, qos.RESULT)
        camera = probe.node.create_publisher(Image, names.CAMERA_IMAGE, qos.CAMERA_PUB)
        frame = _field_frame(fixtures, 0)
        assert _state(probe, PERCEPTION) == "unconfigured"
        assert _change(probe, Transition.TRANSITION_CONFIGURE, PERCEPTION)  # loads the network
        assert _state(probe, PERCEPTION) == "inactive"
        session.wait_until(lambda: camera.get_subscription_count() > 0, 60, "perception's camera subscription")
        _publish(probe, camera, frame, 2.0)
        assert not lines, "an inactive perception node published lines"

        assert _change(probe, Transition.TRANSITION_ACTIVATE, PERCEPTION)
        end = time.monotonic() + 60
        while not lines:
            assert time.monotonic() < end, f"no line from active perception; it said:\n{session.log.tail()}"
            _publish(probe, camera, frame, 0.5)

        assert _change(probe, Transition.TRANSITION_DEACTIVATE, PERCEPTION)
        asked = time.monotonic()
        _publish(probe, camera, frame, 2.0)
        assert not [m for t, m in list(lines) if t > asked + 0.5], "a deactivated perception node published lines"
        assert _change(probe, Transition.TRANSITION_CLEANUP, PERCEPTION)
        assert _state(probe, PERCEPTION) == "unconfigured"
        session.check()
        assert "Traceback" not in session.log.text()


def test_a_configure_that_fails_leaves_perception_unconfigured_with_the_reason(tmp_path):
    missing = tmp_path / "nope.pt"
    with GraphSession([node("perception", ["-p", "managed:=true", "-p", f"model_path:={missing}"])]) as session:
        probe = session.probe("croprow_test_lifecycle_failure")
        assert not _change(probe, Transition.TRANSITION_CONFIGURE, PERCEPTION)
        assert _state(probe, PERCEPTION) == "unconfigured"
        session.wait_until(lambda: "configure failed" in session.log.text(), 10, "the reason in the log")
        assert "model file not found" in session.log.text() and "Traceback" not in session.log.text()
        session.check()  # the process lives on: a lifecycle manager may configure it again
