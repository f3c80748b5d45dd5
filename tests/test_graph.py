"""The real perception and controller nodes as separate processes over DDS, fed field images."""
import time

import numpy as np
import pytest
from geometry_msgs.msg import TwistStamped
from graph_helpers import field_frame, publish_frames
from sensor_msgs.msg import Image

from croprow_bringup.session import GraphSession, node
from croprow_msgs_py import names, qos
from croprow_msgs_py.line_msg import decode_line, line_message_type

pytestmark = [pytest.mark.graph]


@pytest.fixture(scope="module")
def graph():
    with GraphSession([node("perception", ["-p", "threads:=1"]),
                       node("controller", ["-p", "armed_on_start:=true"])]) as session:
        yield session, session.probe("croprow_test_graph")


def test_line_and_cmd_vel_follow_the_row_and_stop_when_images_stop(graph, fixtures):
    session, probe = graph
    lines = probe.record(line_message_type(), names.LINE, qos.RESULT)
    cmds = probe.record(TwistStamped, names.CMD_VEL, qos.CMD_VEL)
    pub = probe.node.create_publisher(Image, names.CAMERA_IMAGE, qos.CAMERA_PUB)
    session.wait_until(lambda: pub.get_subscription_count() > 0, 60, "the perception node to subscribe")

    angular = {}
    published = set()
    for side, x0 in (("row right of centre", 0), ("row left of centre", 80)):
        frame = field_frame(fixtures, x0)
        stamps = set(publish_frames(probe, pub, frame, 4.0))
        published |= stamps

        def answered(stamps=stamps):
            decoded = [(t, decode_line(m)) for t, m in list(lines)]
            return [(t, ln) for t, ln in decoded if (ln.stamp_sec, ln.stamp_nanosec) in stamps]
        # a line of the previous side may still arrive now (busy machine): lines are matched to the
        # images by stamp, not by arrival order
        session.wait_until(lambda: len(answered()) > 5, 30, f"line messages ({side})")
        arrivals, new = zip(*answered())
        session.wait_until(lambda a=arrivals[3]: sum(t > a for t, _ in list(cmds)) >= 3, 10,
                           f"cmd_vel answering the lines ({side})")
        arrivals, new = zip(*answered())  # all of this side's lines by now
        # every line carries the stamp and frame of an image that was published
        assert all((ln.stamp_sec, ln.stamp_nanosec) in published
                   for ln in (decode_line(m) for _, m in list(lines)))
        assert all(ln.frame_id == names.CAMERA_OPTICAL_FRAME for ln in new)
        assert sum(ln.found for ln in new) >= len(new) * 0.8
        # the commands that answer this side's lines (the first lines turn the filter over); not those
        # after its last line: the images have stopped by then and the stale limit stops the robot
        answering = [m.twist for t, m in list(cmds) if arrivals[3] < t <= arrivals[-1]] or \
            [m.twist for t, m in list(cmds) if t > arrivals[3]][:3]
        # the robot drives while the row is seen; where the machine is too busy for the 0.5 s stale limit
        # (lines older than that on arrival) it stops and starts again, so the steering is read off the
        # commands that move it
        moving = [c for c in answering if c.linear.x > 0]
        assert moving, f"robot should drive while the row is seen: {[c.linear.x for c in answering]}"
        angular[side] = float(np.median([c.angular.z for c in moving[-10:]]))
    assert angular["row right of centre"] < 0 < angular["row left of centre"], angular

    last_image = time.monotonic()
    probe.wait_for(lambda: any(t > last_image + 0.2 and m.twist.linear.x == 0 for t, m in cmds), 3,
                   "a zero cmd_vel after the images stopped")
    first_zero = min(t for t, m in cmds if t > last_image and m.twist.linear.x == 0 and m.twist.angular.z == 0)
    assert first_zero - last_image <= 0.6
    time.sleep(0.5)
    assert all(m.twist.linear.x == 0 and m.twist.angular.z == 0 for t, m in cmds if t > first_zero)
    session.check()


def test_the_perception_node_gates_one_broken_frame(graph, fixtures):
    """A single frame whose line jumps (the same field cut 80 px over) between frames of one row is
    published with confidence 0 (the controller counts a bad frame and holds its command:
    ``test_tracking.py``); the row it knows is accepted again at once."""
    session, probe = graph
    lines = probe.record(line_message_type(), names.LINE, qos.RESULT)
    pub = probe.node.create_publisher(Image, names.CAMERA_IMAGE, qos.CAMERA_PUB)
    session.wait_until(lambda: pub.get_subscription_count() > 0, 60, "the perception node to subscribe")
    steady, broken = field_frame(fixtures, 0), field_frame(fixtures, 80)

    def line_of(stamps):
        return [ln for ln in (decode_line(m) for _, m in list(lines)) if (ln.stamp_sec, ln.stamp_nanosec) in stamps]
    first = set(publish_frames(probe, pub, steady, 2.0))
    session.wait_until(lambda: len(line_of(first)) >= 5, 30, "lines for the steady frames")
    (jump,) = publish_frames(probe, pub, broken, 0.05)
    # nothing else is sent until it is answered: the perception node keeps only the newest frame
    session.wait_until(lambda: len(line_of({jump})) == 1, 30, "the broken frame's line")
    after = set(publish_frames(probe, pub, steady, 1.0))
    session.wait_until(lambda: len(line_of(after)) >= 3, 30, "lines for the frames after it")
    (gated,) = line_of({jump})
    assert gated.found and gated.confidence == 0.0 and gated.curve_confidence == 0.0
    assert all(ln.confidence > 0 for ln in line_of(first) + line_of(after))
    session.check()
