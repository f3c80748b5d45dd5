"""The FollowRow action called as a behaviour tree calls it: an rclpy ActionClient in this process, the
simulator, perception and controller as processes over DDS on simulated time (``croprow launch sim``'s
graph). A 3-row field driven to the last row's end; cancel; a camera outage that aborts the goal; and,
with lines from this process instead of the simulator, deactivate and shutdown of the controller."""
from __future__ import annotations

import math
import time

import pytest
from action_msgs.msg import GoalStatus
from geometry_msgs.msg import TwistStamped
from graph_helpers import change_state, drive_until_moving, is_zero, moving, plausible_line
from lifecycle_msgs.msg import Transition
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.action import ActionClient

from croprow_bringup.session import GraphSession, node
from croprow_interfaces.action import FollowRow
from croprow_msgs_py import names, qos

pytestmark = [pytest.mark.graph]

ACTION = "/" + names.FOLLOW_ROW
SIM_TIME = ["-p", "use_sim_time:=true"]
SPACING_M = 0.6  # the field scenario's row spacing


def _graph(sets: list[str], start_lateral_m: float = 0.0) -> GraphSession:
    sim = ["-p", "scenario:=field", "-p", f"scenario_set:={';'.join(sets)}", "-p", "start_x_m:=0.2",
           "-p", f"start_lateral_m:={start_lateral_m}"]
    return GraphSession([node("sim", sim), node("perception", SIM_TIME), node("controller", SIM_TIME)])


class BehaviourTree:
    """What a behaviour tree's action node does: send a goal, take its feedback, cancel, wait for the result."""

    def __init__(self, session: GraphSession) -> None:
        self.session = session
        self.probe = session.probe("croprow_test_follow_row")
        self.client = ActionClient(self.probe.node, FollowRow, ACTION)
        self.cmds = self.probe.record(TwistStamped, names.CMD_VEL, qos.CMD_VEL)
        assert self.client.wait_for_server(timeout_sec=90), f"{ACTION} not served; the nodes said:\n" \
            f"{session.log.tail()}"
        self.feedback: list[tuple[float, FollowRow.Feedback]] = []
        self.results: dict[bytes, object] = {}

    def done(self, future, timeout: float, what: str):
        """The future's result, once it is done (AssertionError naming ``what`` after ``timeout`` s)."""
        self.session.wait_until(future.done, timeout, what)
        return future.result()

    def send(self, rows: int, at_row_end: str = "", first_turn: str = ""):
        self.feedback.clear()
        goal = FollowRow.Goal(rows=rows, at_row_end=at_row_end, first_turn=first_turn)
        handle = self.done(self.client.send_goal_async(
            goal, feedback_callback=lambda m: self.feedback.append((time.monotonic(), m.feedback))),
            30, "the goal's acceptance")
        assert handle.accepted
        # asked at once, as a behaviour tree asks: the result also comes from a server on its way out
        self.results[bytes(handle.goal_id.uuid)] = handle.get_result_async()
        return handle

    def result(self, handle, timeout: float):
        return self.done(self.results[bytes(handle.goal_id.uuid)], timeout, "the goal's result")

    def wait_driving(self, since: float, metres: float = 0.3, timeout: float = 120) -> None:
        self.session.wait_until(lambda: self.feedback and self.feedback[-1][1].distance_m >= metres
                                and moving(self.cmds, since), timeout, f"the robot to drive {metres} m")


def _rate_hz(feedback) -> float:
    times = [t for t, _ in feedback]
    return (len(times) - 1) / (times[-1] - times[0])


@pytest.mark.sim
@pytest.mark.slow
def test_three_rows_done_with_feedback_at_2_hz_or_more():
    # start on the right-hand row of three: turn left into the middle one, then right into the last
    with _graph(["field.row_length=3.0", "field.row_count=3"], start_lateral_m=-SPACING_M) as session:
        bt = BehaviourTree(session)
        handle = bt.send(3, FollowRow.Goal.AT_ROW_END_SERPENTINE, "left")
        answer = bt.result(handle, 600)
        r = answer.result
        assert answer.status == GoalStatus.STATUS_SUCCEEDED, (r, session.log.tail())
        assert r.code == FollowRow.Result.CODE_DONE and r.rows_completed == 3, r
        assert r.distance_m > 3 * 2.5, r  # three rows of 3 m from 0.2 m in, and two headland turns
        rate = _rate_hz(bt.feedback)
        print(f"feedback: {len(bt.feedback)} messages at {rate:.2f} Hz; result {r.reason!r}, "
              f"{r.distance_m:.2f} m")
        assert rate >= 2.0, rate
        states = {f.state for _, f in bt.feedback}
        assert {"FOLLOW", "TURN", "ENTER"} <= states, states
        assert [f.row_index for _, f in bt.feedback][-1] >= 2
        assert any(math.isfinite(f.lateral_error_m) and math.isfinite(f.to_row_end_m) for _, f in bt.feedback)
        stopped = time.monotonic()
        time.sleep(1.0)
        assert not moving(bt.cmds, stopped), "the robot drove after the goal succeeded"
        session.check()


def test_deactivate_and_shutdown_abort_an_active_goal():
    """A lifecycle manager's deactivate, then the process's SIGINT: each ends the goal (CODE_DISARMED), and the
    client has the result (the controller spins until it is sent before it exits)."""
    with GraphSession([node("controller", ["-p", "managed:=true"])]) as session:
        assert change_state(session.probe("croprow_test_manager"), Transition.TRANSITION_CONFIGURE)
        bt = BehaviourTree(session)
        pub = bt.probe.node.create_publisher(type(plausible_line(0, 0)), names.LINE, qos.RESULT)
        r = bt.result(bt.send(0, FollowRow.Goal.AT_ROW_END_SERPENTINE), 30).result
        assert r.code == FollowRow.Result.CODE_REJECTED and "inactive" in r.reason, r
        for leave in (Transition.TRANSITION_DEACTIVATE, None):
            assert change_state(bt.probe, Transition.TRANSITION_ACTIVATE)
            handle = bt.send(0, FollowRow.Goal.AT_ROW_END_SERPENTINE)
            drive_until_moving(session, bt.probe, pub, bt.cmds, 0.5)
            left = time.monotonic()
            if leave is not None:
                assert change_state(bt.probe, leave)
                answer = bt.result(handle, 30)
                assert answer.result.reason == "disarmed (deactivated)", answer.result
            else:
                session.graph.stop()
                future = bt.results[bytes(handle.goal_id.uuid)]
                bt.probe.wait_for(future.done, 10, "the result after the controller exited")
                answer = future.result()
                assert answer.result.reason.startswith("shutting down"), answer.result
            assert answer.status == GoalStatus.STATUS_ABORTED
            assert answer.result.code == FollowRow.Result.CODE_DISARMED
            assert any(t > left and is_zero(m) for t, m in list(bt.cmds)), "no zero on the way out"


def _set_camera(bt: BehaviourTree, on: bool) -> None:
    client = bt.probe.node.create_client(SetParameters, f"/{names.SIM_NODE}/set_parameters")
    assert client.wait_for_service(timeout_sec=30)
    value = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=on)
    answer = bt.done(client.call_async(SetParameters.Request(parameters=[Parameter(name="camera", value=value)])),
                      30, "the sim's parameter service")
    assert answer.results[0].successful, answer.results[0].reason


@pytest.fixture(scope="module")
def long_row():
    """A field of long rows: goals that are cancelled or aborted part-way, one after the other. Its graph
    lives until the module's end: the tests that start their own graph come before its first use."""
    with _graph(["field.row_length=40.0", "field.row_count=3"]) as session:
        yield BehaviourTree(session)


@pytest.mark.sim
def test_invalid_goals_and_a_second_goal_are_refused_with_their_reason_and_cancel_stops_at_once(long_row):
    bt = long_row
    r = bt.result(bt.send(3, "sideways"), 30).result
    assert r.code == FollowRow.Result.CODE_REJECTED and "at_row_end must be one of" in r.reason, r
    r = bt.result(bt.send(3, FollowRow.Goal.AT_ROW_END_STOP), 30).result
    assert r.code == FollowRow.Result.CODE_REJECTED and "rows must be 1" in r.reason, r

    start = time.monotonic()
    handle = bt.send(0, FollowRow.Goal.AT_ROW_END_SERPENTINE)  # until cancelled
    bt.wait_driving(start)
    second = bt.result(bt.send(1, FollowRow.Goal.AT_ROW_END_STOP), 30)
    assert second.result.code == FollowRow.Result.CODE_REJECTED and "cancel it first" in second.result.reason
    assert moving(bt.cmds, time.monotonic() - 2.0), "the refused goal stopped the active one"

    sent = time.monotonic()
    cancel = bt.done(handle.cancel_goal_async(), 30, "the cancel response")
    assert len(cancel.goals_canceling) == 1
    zero = min(t for t, m in list(bt.cmds) if t > sent and is_zero(m))
    answer = bt.result(handle, 30)
    print(f"cancel → zero cmd_vel after {1000 * (zero - sent):.0f} ms")
    assert zero - sent <= 0.2, zero - sent
    assert answer.status == GoalStatus.STATUS_CANCELED
    assert answer.result.code == FollowRow.Result.CODE_CANCELED and answer.result.distance_m > 0.3, answer.result
    time.sleep(1.0)
    assert not moving(bt.cmds, zero), "the robot drove after the cancel"
    bt.session.check()


@pytest.mark.sim
def test_a_camera_outage_aborts_the_goal_as_stale(long_row):
    bt = long_row
    start = time.monotonic()
    handle = bt.send(0, FollowRow.Goal.AT_ROW_END_SERPENTINE)
    bt.wait_driving(start)
    try:
        cut = time.monotonic()
        _set_camera(bt, False)
        answer = bt.result(handle, 60)
    finally:
        _set_camera(bt, True)
    r = answer.result
    print(f"camera cut → result {r.reason!r} after {time.monotonic() - cut:.1f} s")
    assert answer.status == GoalStatus.STATUS_ABORTED, r
    assert r.code == FollowRow.Result.CODE_STALE and "crop-row line is stale" in r.reason, r
    zero = min(t for t, m in list(bt.cmds) if t > cut and is_zero(m))
    assert not moving(bt.cmds, zero + 0.05), "the robot drove after the abort"
    bt.session.check()

