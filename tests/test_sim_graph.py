"""The real graph (sim node + perception + controller processes over DDS) on a short simulated row."""
import json
import math
import time

import pytest
from geometry_msgs.msg import TwistStamped

from croprow_bringup.experiment import run_servoing
from croprow_msgs_py import names, qos
from croprow_msgs_py.probe import Probe

pytestmark = [pytest.mark.graph, pytest.mark.sim]


def test_robot_stays_on_a_short_row(tmp_path):
    summary = run_servoing(trials=2, out=tmp_path, max_heading=10.0, progress=False,
                           overrides=["field.row_length=2.0", "field.row_count=9"])
    assert summary["trials"] == 2 and summary["departures"] == 0, summary
    assert summary["mean_abs_lateral_cm"] < 8.0, summary
    assert summary["never_settled"] == 0, summary
    trials = json.loads((tmp_path / "trials.json").read_text())
    # a frame whose line misses the lockstep time-out counts as not detected: loose on a busy machine
    assert all(t["frames"] > 100 and t["detection_rate"] > 0.5 for t in trials), trials
    assert (tmp_path / "servoing.png").stat().st_size > 10_000


def test_malformed_cmd_vel_is_ignored():
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from croprow_sim.node import SimNode

    ctx = Context()
    rclpy.init(context=ctx)
    sim = SimNode({"scenario_set": "field.row_count=3"}, autostart=False, context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(sim)
    try:
        with Probe("croprow_test_cmd") as probe:
            pub = probe.node.create_publisher(TwistStamped, names.CMD_VEL, qos.CMD_VEL)
            deadline = time.monotonic() + 20
            while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.05)
            for v, w in ((0.3, 0.1), (math.nan, 0.2), (0.5, math.inf)):
                msg = TwistStamped()
                msg.twist.linear.x, msg.twist.angular.z = v, w
                pub.publish(msg)
                end = time.monotonic() + 0.5
                while time.monotonic() < end:
                    ex.spin_once(timeout_sec=0.05)
            assert sim.sim.robot.cmd == pytest.approx((0.3, 0.1))  # the NaN/inf commands were not applied
    finally:
        sim.close()
        sim.destroy_node()
        rclpy.shutdown(context=ctx)
