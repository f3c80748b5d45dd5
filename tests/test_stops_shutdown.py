"""Shutdown seen from outside: SIGINT/SIGTERM to a controller process and to `croprow launch`, while it drives;
another process must hear a zero last (docs/user/stopping.md). Each test has a graph of its own."""
from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from graph_helpers import diagnostic_status, drive_until_moving, is_zero, moving, stream_lines, twist_of

from croprow_bringup.dds import graph_environment
from croprow_bringup.session import GraphSession, node
from croprow_msgs_py import names, qos
from croprow_msgs_py.line_msg import line_message_type
from croprow_msgs_py.probe import Probe

pytestmark = [pytest.mark.graph]


@pytest.mark.parametrize("sig,stamped", [(signal.SIGINT, True), (signal.SIGTERM, False)])
def test_zero_cmd_vel_after_a_signal(sig, stamped):
    """Ctrl-C (SIGINT) or SIGTERM while driving and while lines still come: the last command heard by
    another process is zero (Twist when stamped is false)."""
    msg_type = TwistStamped if stamped else Twist
    with GraphSession([node("controller", ["-p", "armed_on_start:=true", "-p",
                                           f"stamped:={'true' if stamped else 'false'}"])]) as session:
        probe = session.probe("croprow_test_signal")
        cmds = probe.record(msg_type, names.CMD_VEL, qos.CMD_VEL)
        diags = probe.record(DiagnosticArray, names.DIAGNOSTICS, qos.RESULT)
        pub = probe.node.create_publisher(line_message_type(), names.LINE, qos.RESULT)
        session.wait_until(lambda: pub.get_subscription_count() > 0 and len(cmds) > 0, 60, "the controller")
        drive_until_moving(session, probe, pub, cmds)
        proc = session.graph.procs["controller"]
        sent = time.monotonic()
        proc.send_signal(sig)
        end = time.monotonic() + 20
        while proc.poll() is None and time.monotonic() < end:
            stream_lines(probe, pub, 0.1)
        assert proc.poll() == 0, f"exit code {proc.poll()}; it said:\n{session.log.tail()}"
        time.sleep(0.5)
        last_t, last = cmds[-1]
        assert last_t > sent and is_zero(last), f"last command {twist_of(last)}"
        assert f"stopping: shutting down ({sig.name})" in session.log.text()
        st = diagnostic_status(diags)  # the controller's last word on /diagnostics says why it stopped
        assert diags[-1][0] > sent and st["stop_reason"] == "SHUTDOWN" and st["armed"] == "False", st


def test_an_interrupted_launcher_stops_each_controller_with_a_zero(tmp_path):
    """`croprow launch robot --armed` interrupted (Ctrl-C reaches the launcher only: its nodes run in
    their own sessions): it passes the signal on, and the controller's zero reaches another process."""
    env = graph_environment()
    launch = subprocess.Popen([sys.executable, "-m", "croprow_bringup.cli", "launch", "robot", "--armed"], env=env,
                              stdout=open(tmp_path / "launch.log", "w"), stderr=subprocess.STDOUT)
    try:
        with Probe("croprow_test_launch") as probe:
            cmds = probe.record(TwistStamped, names.CMD_VEL, qos.CMD_VEL)
            pub = probe.node.create_publisher(line_message_type(), names.LINE, qos.RESULT)
            probe.wait_for(lambda: pub.get_subscription_count() >= 1 and len(cmds) > 0, 120,
                           "the launched controller")
            start = time.monotonic()
            while not moving(cmds, start):
                assert time.monotonic() < start + 30 and launch.poll() is None, (tmp_path / "launch.log").read_text()
                stream_lines(probe, pub, 0.25)
            stream_lines(probe, pub, 1.0)
            sent = time.monotonic()
            launch.send_signal(signal.SIGINT)
            end = time.monotonic() + 30
            while launch.poll() is None and time.monotonic() < end:
                stream_lines(probe, pub, 0.1)
            time.sleep(0.5)
            log = (tmp_path / "launch.log").read_text()
            assert launch.poll() == 0, log
            last_t, last = cmds[-1]
            assert last_t > sent and is_zero(last), f"last command {twist_of(last)}; launch output:\n{log}"
            assert "shutting down (SIGINT)" in log
    finally:
        if launch.poll() is None:
            launch.kill()
