"""The managed nodes driven as a lifecycle manager drives them: the controller (or perception) in its own
process with ``managed:=true``, this process calling lifecycle_msgs ChangeState and GetState, sending lines
(or camera frames) and recording cmd_vel (or lines)."""
from __future__ import annotations

import time

import pytest
from geometry_msgs.msg import TwistStamped
from graph_helpers import (
    CONTROLLER,
    PERCEPTION,
    call_service,
    change_state,
    drive_until_moving,
    field_frame,
    first_zero,
    is_zero,
    lifecycle_state,
    moving,
    publish_frames,
    stream_lines,
)
from lifecycle_msgs.msg import Transition
from rclpy.node import NodeNameNonExistentError
from sensor_msgs.msg import Image
from std_srvs.srv import SetBool

from croprow_bringup.session import GraphSession, node
from croprow_msgs_py import names, qos
from croprow_msgs_py.line_msg import line_message_type
from croprow_msgs_py.mission_msg import decode_mission, mission_message_type

pytestmark = [pytest.mark.graph]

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
    return call_service(probe, SetBool, f"{CONTROLLER}/enable", SetBool.Request(data=data))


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
        assert lifecycle_state(probe) == "unconfigured"
        # unconfigured: no topics and no arming service yet
        services = _services_of(probe, names.CONTROLLER_NODE)
        assert f"{CONTROLLER}/enable" not in services
        assert change_state(probe, Transition.TRANSITION_CONFIGURE) and lifecycle_state(probe) == "inactive"
        refused = _enable(probe, True)
        assert not refused.success and "inactive" in refused.message, refused

        assert change_state(probe, Transition.TRANSITION_ACTIVATE) and lifecycle_state(probe) == "active"
        probe.wait_for(lambda: mission, 10, "the mission state")
        stream_lines(probe, lines, 1.0)
        assert not _armed(mission) and not moving(cmds, 0.0), "activate armed without armed_on_start"
        assert _enable(probe, True).success
        session.wait_until(lambda: lines.get_subscription_count() > 0, 30, "the controller's line subscription")
        drive_until_moving(session, probe, lines, cmds)

        asked = time.monotonic()
        assert change_state(probe, Transition.TRANSITION_DEACTIVATE) and lifecycle_state(probe) == "inactive"
        probe.wait_for(lambda: any(t > asked and is_zero(m) for t, m in list(cmds)), 10, "a zero on deactivate")
        stream_lines(probe, lines, 1.0)
        assert not moving(cmds, first_zero(cmds, asked)), "an inactive controller drove"
        probe.wait_for(lambda: not _armed(mission), 10, "disarmed in the mission state")
        assert decode_mission(mission[-1][1])["stop_reason"] == "DISARMED"
        assert not _enable(probe, True).success

        # active again: armed only by a new ~/enable
        assert change_state(probe, Transition.TRANSITION_ACTIVATE)
        again = time.monotonic()
        stream_lines(probe, lines, 1.0)
        assert not moving(cmds, again), "re-activation armed the controller"
        assert change_state(probe, Transition.TRANSITION_DEACTIVATE)

        assert change_state(probe, Transition.TRANSITION_CLEANUP) and lifecycle_state(probe) == "unconfigured"
        assert change_state(probe, Transition.TRANSITION_CONFIGURE) and lifecycle_state(probe) == "inactive"
        assert change_state(probe, Transition.TRANSITION_INACTIVE_SHUTDOWN) and lifecycle_state(probe) == "finalized"
        session.check()
        assert "deactivate failed" not in session.log.text() and "Traceback" not in session.log.text()
    finally:
        session.stop()


def test_armed_on_start_arms_on_activate_and_shutdown_from_active_stops():
    session, probe, cmds, mission, lines = _graph("-p", "armed_on_start:=true")
    try:
        assert change_state(probe, Transition.TRANSITION_CONFIGURE)
        stream_lines(probe, lines, 0.5)
        assert not _armed(mission) and not moving(cmds, 0.0), "an inactive controller armed"
        assert change_state(probe, Transition.TRANSITION_ACTIVATE)
        probe.wait_for(lambda: _armed(mission), 10, "armed on activate")
        session.wait_until(lambda: lines.get_subscription_count() > 0, 30, "the controller's line subscription")
        drive_until_moving(session, probe, lines, cmds)
        asked = time.monotonic()
        assert change_state(probe, Transition.TRANSITION_ACTIVE_SHUTDOWN) and lifecycle_state(probe) == "finalized"
        probe.wait_for(lambda: any(t > asked and is_zero(m) for t, m in list(cmds)), 10, "a zero on shutdown")
        stream_lines(probe, lines, 1.0)
        assert not moving(cmds, first_zero(cmds, asked)), "a finalized controller drove"
        session.check()
    finally:
        session.stop()


def test_perception_answers_frames_only_while_active(fixtures):
    with GraphSession([node("perception", ["-p", "managed:=true", "-p", "threads:=1"])]) as session:
        probe = session.probe("croprow_test_lifecycle_perception")
        lines = probe.record(line_message_type(), names.LINE, qos.RESULT)
        camera = probe.node.create_publisher(Image, names.CAMERA_IMAGE, qos.CAMERA_PUB)
        frame = field_frame(fixtures, 0)
        assert lifecycle_state(probe, PERCEPTION) == "unconfigured"
        assert change_state(probe, Transition.TRANSITION_CONFIGURE, PERCEPTION)  # loads the network
        assert lifecycle_state(probe, PERCEPTION) == "inactive"
        session.wait_until(lambda: camera.get_subscription_count() > 0, 60, "perception's camera subscription")
        publish_frames(probe, camera, frame, 2.0)
        assert not lines, "an inactive perception node published lines"

        assert change_state(probe, Transition.TRANSITION_ACTIVATE, PERCEPTION)
        end = time.monotonic() + 60
        while not lines:
            assert time.monotonic() < end, f"no line from active perception; it said:\n{session.log.tail()}"
            publish_frames(probe, camera, frame, 0.5)

        assert change_state(probe, Transition.TRANSITION_DEACTIVATE, PERCEPTION)
        asked = time.monotonic()
        publish_frames(probe, camera, frame, 2.0)
        assert not [m for t, m in list(lines) if t > asked + 0.5], "a deactivated perception node published lines"
        assert change_state(probe, Transition.TRANSITION_CLEANUP, PERCEPTION)
        assert lifecycle_state(probe, PERCEPTION) == "unconfigured"
        session.check()
        assert "Traceback" not in session.log.text()


def test_a_configure_that_fails_leaves_perception_unconfigured_with_the_reason(tmp_path):
    missing = tmp_path / "nope.pt"
    with GraphSession([node("perception", ["-p", "managed:=true", "-p", f"model_path:={missing}"])]) as session:
        probe = session.probe("croprow_test_lifecycle_failure")
        assert not change_state(probe, Transition.TRANSITION_CONFIGURE, PERCEPTION)
        assert lifecycle_state(probe, PERCEPTION) == "unconfigured"
        session.wait_until(lambda: "configure failed" in session.log.text(), 10, "the reason in the log")
        assert "model file not found" in session.log.text() and "Traceback" not in session.log.text()
        session.check()  # the process lives on: a lifecycle manager may configure it again
