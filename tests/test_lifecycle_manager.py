"""The lifecycle manager: its sequencing in plain Python (order, rollback), then the manager process driving
perception and the controller (each in its own process, managed:=true) over DDS, checked from this process
with lifecycle_msgs GetState and the cmd_vel it hears."""
from __future__ import annotations

import signal
import time

import pytest
from graph_helpers import PERCEPTION, is_zero, lifecycle_state

from croprow_bringup.lifecycle import ACTIVE, INACTIVE, UNCONFIGURED, LifecycleSequence
from croprow_msgs_py.errors import LifecycleError

pytestmark = [pytest.mark.unit]  # the manager-process tests are marked graph too

UP = {("unconfigured", "configure"): "inactive", ("inactive", "activate"): "active"}
DOWN = {("active", "deactivate"): "inactive", ("inactive", "cleanup"): "unconfigured"}


class FakeNodes:
    """Managed nodes as the lifecycle state machine: ``refuse`` {(node, transition)} fail and stay where they
    are (perception's configure without a model); ``silent`` nodes never show their services."""

    def __init__(self, nodes, refuse=(), silent=(), start=UNCONFIGURED):
        self.states = {n: start for n in nodes}
        self.refuse, self.silent = set(refuse), set(silent)
        self.calls: list[tuple[str, str]] = []

    def wait(self, node, timeout_s):
        return node not in self.silent

    def state(self, node, timeout_s):
        return self.states[node]

    def change(self, node, transition, timeout_s):
        self.calls.append((node, transition))
        after = {**UP, **DOWN}.get((self.states[node], transition))
        if after is None or (node, transition) in self.refuse:
            return False
        self.states[node] = after
        return True


NODES = ["croprow_perception", "croprow_controller"]


def test_startup_configures_then_activates_each_node_in_order():
    fake = FakeNodes(NODES)
    summary = LifecycleSequence(NODES, fake).startup()
    assert fake.calls == [("croprow_perception", "configure"), ("croprow_perception", "activate"),
                          ("croprow_controller", "configure"), ("croprow_controller", "activate")]
    assert summary == "croprow_perception configured, active; croprow_controller configured, active"
    assert fake.states == {n: ACTIVE for n in NODES}


def test_stop_deactivates_in_reverse_order_and_shutdown_also_cleans_up():
    fake = FakeNodes(NODES, start=ACTIVE)
    sequence = LifecycleSequence(NODES, fake)
    summary, problems = sequence.stop(INACTIVE)
    assert fake.calls == [("croprow_controller", "deactivate"), ("croprow_perception", "deactivate")]
    assert summary == "croprow_controller deactivated; croprow_perception deactivated" and problems == []
    fake.calls.clear()
    sequence.stop(UNCONFIGURED)
    assert fake.calls == [("croprow_controller", "cleanup"), ("croprow_perception", "cleanup")]
    assert sequence.startup()  # from unconfigured again
    assert fake.states == {n: ACTIVE for n in NODES}


def test_startup_goes_on_from_where_each_node_is():
    fake = FakeNodes(NODES, start=INACTIVE)
    fake.states["croprow_controller"] = ACTIVE
    assert LifecycleSequence(NODES, fake).startup() == "croprow_perception active"
    assert fake.calls == [("croprow_perception", "activate")]


def test_a_failed_configure_names_the_node_and_touches_no_later_node():
    fake = FakeNodes(NODES, refuse={("croprow_perception", "configure")})
    with pytest.raises(LifecycleError) as err:
        LifecycleSequence(NODES, fake).startup()
    assert err.value.node == "croprow_perception" and err.value.transition == "configure"
    assert str(err.value) == "croprow_perception configure failed (it is unconfigured); no node was left up"
    assert fake.calls == [("croprow_perception", "configure")]
    assert fake.states == {n: UNCONFIGURED for n in NODES}


def test_a_failure_later_brings_the_nodes_already_up_back_down_in_reverse_order():
    fake = FakeNodes(NODES, refuse={("croprow_controller", "activate")})
    with pytest.raises(LifecycleError, match="croprow_controller activate failed") as err:
        LifecycleSequence(NODES, fake).startup()
    assert fake.calls[4:] == [("croprow_controller", "cleanup"), ("croprow_perception", "deactivate"),
                              ("croprow_perception", "cleanup")]
    assert "brought back down: croprow_controller cleaned up; croprow_perception deactivated, cleaned up" \
        in str(err.value)
    assert fake.states == {n: UNCONFIGURED for n in NODES}


def test_a_node_that_never_appears_is_named():
    fake = FakeNodes(NODES, silent={"croprow_controller"})
    with pytest.raises(LifecycleError, match="croprow_controller: no lifecycle services") as err:
        LifecycleSequence(NODES, fake, service_timeout_s=0.1).startup()
    assert "croprow_perception deactivated, cleaned up" in str(err.value)
    assert fake.states["croprow_perception"] == UNCONFIGURED


def test_an_unanswered_transition_and_a_finalized_node_are_failures():
    fake = FakeNodes(NODES)
    fake.change = lambda node, transition, timeout_s: None
    with pytest.raises(LifecycleError, match="croprow_perception configure not answered within 5 s"):
        LifecycleSequence(NODES, fake, transition_timeout_s=5).startup()
    gone = FakeNodes(NODES, start="finalized")
    with pytest.raises(LifecycleError, match="croprow_perception is finalized: restart it"):
        LifecycleSequence(NODES, gone).startup()


def test_an_interrupted_startup_stops_going_up_and_a_stop_still_goes_down():
    fake = FakeNodes(NODES)
    asked = []
    sequence = LifecycleSequence(NODES, fake, interrupted=lambda: bool(asked))
    original = fake.change

    def change(node, transition, timeout_s):
        if (node, transition) == ("croprow_perception", "activate"):
            asked.append(1)  # Ctrl-C during perception's activate
        return original(node, transition, timeout_s)

    fake.change = change
    with pytest.raises(LifecycleError, match="interrupted"):
        sequence.startup()
    assert ("croprow_controller", "configure") not in fake.calls
    assert sequence.stop(INACTIVE)[0] == "croprow_perception deactivated"


def test_manager_settings_refuse_an_empty_or_repeated_node_list():
    from croprow_bringup.lifecycle_manager import ManagerSettings
    from croprow_msgs_py.config import build
    from croprow_msgs_py.errors import ConfigError

    assert build(ManagerSettings, {"node_names": ["a", "b"]}).node_names == ("a", "b")
    with pytest.raises(ConfigError, match="at least one"):
        build(ManagerSettings, {"node_names": [""]})
    with pytest.raises(ConfigError, match="twice"):
        build(ManagerSettings, {"node_names": ["a", "a"]})
    with pytest.raises(ConfigError, match="list of strings"):
        build(ManagerSettings, {"node_names": "a"})


# --- the manager process over DDS --------------------------------------------------------------

def _manager(*ros_args: str):
    from croprow_bringup.launcher import NodeSpec

    return NodeSpec("lifecycle", "croprow_bringup.lifecycle_manager", ros_args=list(ros_args))


def _states(probe):
    from croprow_msgs_py import names

    return lifecycle_state(probe, PERCEPTION), lifecycle_state(probe, f"/{names.CONTROLLER_NODE}")


@pytest.mark.graph
def test_the_manager_brings_both_nodes_up_and_its_ctrl_c_deactivates_them_with_a_zero():
    from geometry_msgs.msg import TwistStamped

    from croprow_bringup.session import GraphSession, node
    from croprow_msgs_py import names, qos

    nodes = [node("perception", ["-p", "managed:=true", "-p", "threads:=1"]),
             node("controller", ["-p", "managed:=true", "-p", "armed_on_start:=true"]), _manager()]
    with GraphSession(nodes) as session:
        probe = session.probe("croprow_test_lifecycle_manager")
        cmds = probe.record(TwistStamped, names.CMD_VEL, qos.CMD_VEL)
        session.wait_until(lambda: "lifecycle: croprow_perception configured, active; croprow_controller "
                                   "configured, active" in session.log.text(), 120, "the manager's startup")
        assert _states(probe) == ("active", "active")
        manager = session.graph.procs["lifecycle"]
        asked = time.monotonic()
        manager.send_signal(signal.SIGINT)
        end = time.monotonic() + 60
        while manager.poll() is None:
            assert time.monotonic() < end, session.log.tail()
            time.sleep(0.1)
        assert manager.returncode == 0, session.log.tail()
        assert _states(probe) == ("inactive", "inactive")
        probe.wait_for(lambda: any(t > asked for t, _ in list(cmds)), 10, "the controller's zero on deactivate")
        time.sleep(0.5)
        last_t, last = cmds[-1]
        assert last_t > asked and is_zero(last), f"last command {last}"
        text = session.log.text()
        assert "shutting down (SIGINT): croprow_controller deactivated; croprow_perception deactivated" in text
        assert "Traceback" not in text
        # perception and the controller live on, inactive: a manager started again activates them
        assert session.graph.procs["perception"].poll() is None and session.graph.procs["controller"].poll() is None


@pytest.mark.graph
def test_a_failed_configure_ends_the_manager_naming_the_node_and_leaves_the_controller_down(tmp_path):
    from croprow_bringup.session import GraphSession, node

    missing = tmp_path / "nope.pt"
    nodes = [node("perception", ["-p", "managed:=true", "-p", f"model_path:={missing}"]),
             node("controller", ["-p", "managed:=true"]), _manager("-p", "service_timeout_s:=120.0")]
    with GraphSession(nodes) as session:
        probe = session.probe("croprow_test_lifecycle_manager_failure")
        manager = session.graph.procs["lifecycle"]
        end = time.monotonic() + 120
        while manager.poll() is None:
            assert time.monotonic() < end, session.log.tail()
            time.sleep(0.1)
        text = session.log.text()
        assert manager.returncode == 2, text
        fatal = [ln for ln in text.splitlines() if "[FATAL]" in ln]
        assert fatal == ["[lifecycle] [FATAL] lifecycle: croprow_perception configure failed (it is unconfigured); "
                         "no node was left up"], text
        assert "model file not found" in text
        assert _states(probe) == ("unconfigured", "unconfigured")
