"""Helpers shared by the tests that drive croprow's nodes from outside over DDS: lines and camera frames to
publish, what the recorded commands say, the lifecycle services (one place, so every such test does the
same thing the same way)."""
from __future__ import annotations

import time

import cv2
import numpy as np
from geometry_msgs.msg import TwistStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState

from croprow_msgs_py import names
from croprow_msgs_py.image_conv import numpy_to_image
from croprow_msgs_py.line import CropRowLine
from croprow_msgs_py.line_msg import encode_line

CONTROLLER = f"/{names.CONTROLLER_NODE}"
PERCEPTION = f"/{names.PERCEPTION_NODE}"


# --- what goes in ----------------------------------------------------------------------------------
def plausible_line(sec: int, nsec: int):
    """A plausible line as perception publishes it (image line and ground curve)."""
    return encode_line(CropRowLine(sec, nsec, names.CAMERA_OPTICAL_FRAME, 640, 360, True, 300.0, 330.0, 0.8,
                                   row_offset_m=0.05, row_heading_rad=0.02, row_curvature=0.01,
                                   curve_confidence=0.9, curve_near_m=1.2, curve_far_m=7.0))


def stream_lines(probe, pub, seconds: float, rate_hz: float = 20.0) -> None:
    """Plausible lines stamped now on ``pub`` for ``seconds``."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        now = probe.node.get_clock().now().to_msg()
        pub.publish(plausible_line(now.sec, now.nanosec))
        time.sleep(1 / rate_hz)


def field_frame(fixtures, x0: int) -> np.ndarray:
    """A 640x360 camera-like frame cut from a real field image; x0 moves the central row sideways."""
    img = cv2.cvtColor(cv2.imread(str(fixtures / "field" / "image" / "60.jpg")), cv2.COLOR_BGR2RGB)
    return cv2.resize(img[:, x0:x0 + 240], (640, 360), interpolation=cv2.INTER_AREA)


def publish_frames(probe, pub, frame, seconds: float, rate_hz: float = 10.0) -> list:
    """``frame`` stamped now on ``pub`` for ``seconds``; the stamps sent."""
    stamps = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        now = probe.node.get_clock().now().to_msg()
        pub.publish(numpy_to_image(frame, "rgb8", now, names.CAMERA_OPTICAL_FRAME))
        stamps.append((now.sec, now.nanosec))
        time.sleep(1 / rate_hz)
    return stamps


# --- what comes out --------------------------------------------------------------------------------
def twist_of(msg):
    return msg.twist if isinstance(msg, TwistStamped) else msg


def moving(cmds, since: float) -> list:
    """The times of the recorded commands after ``since`` that move the robot."""
    return [t for t, m in list(cmds) if t > since and (twist_of(m).linear.x != 0 or twist_of(m).angular.z != 0)]


def is_zero(msg) -> bool:
    tw = twist_of(msg)
    return (tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z) == (0,) * 6


def first_zero(cmds, since: float) -> float:
    """When the first zero after ``since`` arrived (a command already in flight may come before it)."""
    return min(t for t, m in list(cmds) if t > since and is_zero(m))


def drive_until_moving(session, probe, pub, cmds, seconds: float = 1.0) -> None:
    """Lines until the controller drives, then ``seconds`` more (the control: a test of a stop could not
    pass on a robot that never moves)."""
    start = time.monotonic()
    end = start + 30
    while not moving(cmds, start):
        assert time.monotonic() < end, f"the controller never drove; it said:\n{session.log.tail()}"
        stream_lines(probe, pub, 0.25)
    stream_lines(probe, pub, seconds)


def diagnostic_status(diags) -> dict:
    """The last recorded DiagnosticArray's first status: message, level and values."""
    st = diags[-1][1].status[0]
    return {"message": st.message, "level": st.level, **{kv.key: kv.value for kv in st.values}}


# --- the lifecycle services ------------------------------------------------------------------------
def call_service(probe, srv_type, name: str, request, timeout: float = 60.0, resend_s: float | None = None):
    """The answer of service ``name``. ``resend_s``: ask again after that long without an answer (an
    idempotent request: right after discovery the server's answer can go to a reply reader it does not
    know yet, and is lost)."""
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


def lifecycle_state(probe, node_name: str = CONTROLLER) -> str:
    """The label of ``node_name``'s lifecycle state ("inactive")."""
    return call_service(probe, GetState, f"{node_name}/get_state", GetState.Request(),
                        resend_s=5.0).current_state.label


def change_state(probe, transition: int, node_name: str = CONTROLLER) -> bool:
    """Ask ``node_name`` for ``transition`` (lifecycle_msgs Transition id); its success."""
    request = ChangeState.Request(transition=Transition(id=transition))
    return call_service(probe, ChangeState, f"{node_name}/change_state", request).success
