"""What cmd_vel a robot's base hears when croprow stops, seen from another process over DDS.

    python docs/results/safe_stops/probe.py > docs/results/safe_stops/probe.txt

Starts the controller (alone, and inside ``croprow launch robot --armed``), feeds it plausible crop-row
lines as perception publishes them, and records /cmd_vel in this process. For each way of stopping it
prints the last command received, when it came, and how many moving commands followed.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from croprow_bringup.dds import graph_environment
from croprow_bringup.session import GraphSession, node, private_domain
from croprow_msgs_py import names, qos
from croprow_msgs_py.line import CropRowLine
from croprow_msgs_py.line_msg import encode_line, line_message_type

os.environ.update(graph_environment("loopback", private_domain(170, 20)))

from geometry_msgs.msg import TwistStamped  # noqa: E402
from std_msgs.msg import Bool  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

from croprow_msgs_py.probe import Probe  # noqa: E402

ENABLE = f"/{names.CONTROLLER_NODE}/enable"


class Bench:
    """The probe's side: lines out, e-stop out, ~/enable calls, cmd_vel in."""

    def __init__(self, probe: Probe) -> None:
        self.probe = probe
        self.cmds = probe.record(TwistStamped, names.CMD_VEL, qos.CMD_VEL)
        self.lines = probe.node.create_publisher(line_message_type(), names.LINE, qos.RESULT)
        self.estop = probe.node.create_publisher(Bool, "/" + names.ESTOP, qos.RESULT)
        self.enable = probe.node.create_client(SetBool, ENABLE)

    def stream(self, seconds: float, rate: float = 20.0) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            now = self.probe.node.get_clock().now().to_msg()
            self.lines.publish(encode_line(CropRowLine(
                now.sec, now.nanosec, names.CAMERA_OPTICAL_FRAME, 640, 360, True, 300.0, 330.0, 0.8,
                row_offset_m=0.05, row_heading_rad=0.02, row_curvature=0.01, curve_confidence=0.9,
                curve_near_m=1.2, curve_far_m=7.0)))
            time.sleep(1 / rate)

    def moving(self, since: float) -> list:
        return [(t, m) for t, m in list(self.cmds) if t > since and (m.twist.linear.x or m.twist.angular.z)]

    def drive(self, timeout: float = 60.0) -> None:
        start = time.monotonic()
        while not self.moving(start):
            if time.monotonic() > start + timeout:
                raise RuntimeError("the controller never drove")
            self.stream(0.25)
        self.stream(1.5)

    def call(self, data: bool) -> SetBool.Response:
        if not self.enable.wait_for_service(timeout_sec=30):
            raise RuntimeError(f"{ENABLE} not available")
        future = self.enable.call_async(SetBool.Request(data=data))
        end = time.monotonic() + 30
        while not future.done() and time.monotonic() < end:
            time.sleep(0.02)
        return future.result()

    def last_before(self, t: float) -> str:
        before = [m for s, m in list(self.cmds) if s <= t]
        return _fmt(before[-1]) if before else "none"

    def report(self, what: str, event: float, extra: str = "") -> None:
        time.sleep(0.5)
        after = [(t, m) for t, m in list(self.cmds) if t > event]
        last_t, last = list(self.cmds)[-1]
        zeros = [t for t, m in after if not (m.twist.linear.x or m.twist.angular.z)]
        first = f"{1000 * (zeros[0] - event):.0f} ms" if zeros else "never"
        print(f"{what}\n  before: {self.last_before(event)}\n"
              f"  first zero after the event: {first}; last command heard: {_fmt(last)}, "
              f"{1000 * (last_t - event):.0f} ms after the event\n"
              f"  commands after the event: {len(after)}, moving ones from 0.6 s on: {len(self.moving(event + 0.6))}"
              + (f"\n  {extra}" if extra else ""))


def _fmt(msg) -> str:
    return f"v = {msg.twist.linear.x:.3f} m/s, w = {msg.twist.angular.z:.3f} rad/s"


def _wait_exit(bench: Bench, proc, timeout: float = 30.0) -> int | None:
    end = time.monotonic() + timeout
    while proc.poll() is None and time.monotonic() < end:
        bench.stream(0.1)  # the camera goes on while the node stops
    return proc.poll()


def lone_controller(sig: signal.Signals) -> None:
    with GraphSession([node("controller", ["-p", "armed_on_start:=true"])]) as session:
        bench = Bench(session.probe("croprow_safe_stops"))
        session.wait_until(lambda: bench.lines.get_subscription_count() > 0 and bench.cmds, 60, "the controller")
        bench.drive()
        proc = session.graph.procs["controller"]
        event = time.monotonic()
        proc.send_signal(sig)
        code = _wait_exit(bench, proc)
        bench.report(f"{sig.name} to the controller process (python -m croprow_control.node)", event,
                     f"exit code {code}")


def launcher(sig: signal.Signals) -> None:
    with tempfile.TemporaryDirectory() as tmp, Probe("croprow_safe_stops_launch") as probe:
        log = Path(tmp) / "launch.log"
        proc = subprocess.Popen([sys.executable, "-m", "croprow_bringup.cli", "launch", "robot", "--armed"],
                                env=dict(os.environ), stdout=open(log, "w"), stderr=subprocess.STDOUT)
        try:
            bench = Bench(probe)
            end = time.monotonic() + 120
            while not (bench.lines.get_subscription_count() > 0 and bench.cmds):
                if time.monotonic() > end or proc.poll() is not None:
                    raise RuntimeError(log.read_text())
                time.sleep(0.1)
            bench.drive()
            event = time.monotonic()
            proc.send_signal(sig)
            code = _wait_exit(bench, proc)
            said = [ln.strip() for ln in log.read_text().splitlines() if "stopping:" in ln]
            bench.report(f"{sig.name} to the launcher (croprow launch robot --armed: perception + controller; "
                         "it passes SIGINT on to each node)",
                         event, f"launcher exit code {code}; the controller logged: {said[-1] if said else 'nothing'}")
        finally:
            if proc.poll() is None:
                proc.kill()


def armed_controller_stops() -> None:
    with GraphSession([node("controller", ["-p", "armed_on_start:=true"])]) as session:
        bench = Bench(session.probe("croprow_safe_stops"))
        session.wait_until(lambda: bench.lines.get_subscription_count() > 0 and bench.estop.get_subscription_count()
                           and bench.cmds, 60, "the controller")
        bench.drive()
        event = time.monotonic()
        answer = bench.call(False)
        bench.stream(2.0)
        bench.report("disarm (~/enable false) while lines keep coming", event, f"service: {answer.message}")

        assert bench.call(True).success
        bench.drive()
        event = time.monotonic()
        bench.estop.publish(Bool(data=True))
        for _ in range(8):
            bench.estop.publish(Bool(data=True))
            bench.stream(0.25)
        answer = bench.call(True)
        bench.report("e-stop pressed (platform/emergency_stop true) while lines keep coming", event,
                     f"arming while pressed: success={answer.success}, message '{answer.message}'")
        released = time.monotonic()
        bench.estop.publish(Bool(data=False))
        bench.stream(2.0)
        print(f"  after release, 2 s of lines: {len(bench.moving(released))} moving commands (a new arm is needed)")
        answer = bench.call(True)
        armed = time.monotonic()
        bench.stream(2.0)
        print(f"  armed again ({answer.message}): {len(bench.moving(armed))} moving commands in 2 s")

        bench.drive()
        event = time.monotonic()
        time.sleep(5.0)
        back = time.monotonic()
        bench.stream(4.0)
        bench.report("camera (line) lost for 5 s, then 4 s of lines again; rearm_after_s = 2 s (default)", event,
                     f"moving commands in the 4 s after the line came back: {len(bench.moving(back))}")
        answer = bench.call(True)
        armed = time.monotonic()
        bench.stream(2.0)
        print(f"  armed again ({answer.message}): {len(bench.moving(armed))} moving commands in 2 s")

        bench.drive()
        event = time.monotonic()
        time.sleep(1.0)
        back = time.monotonic()
        bench.stream(2.0)
        print(f"line lost for 1 s (stop ~0.5 s < rearm_after_s): {len(bench.moving(back))} moving commands in the "
              "2 s after it came back (resumes on its own)")


def main() -> int:
    print("croprow stops as another process hears them on /cmd_vel (TwistStamped)\n")
    lone_controller(signal.SIGINT)
    lone_controller(signal.SIGTERM)
    launcher(signal.SIGINT)
    launcher(signal.SIGTERM)
    armed_controller_stops()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
