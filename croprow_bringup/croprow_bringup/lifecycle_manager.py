"""croprow's lifecycle manager node: brings perception and the controller up through configure and activate
(``lifecycle.py`` decides the order and the rollback), and deactivates them on its own Ctrl-C/SIGTERM, the
controller first, whose deactivate commands zero velocity.

    ros2 run croprow_bringup lifecycle_manager --ros-args -r __ns:=/a200_0000 \\
        -p node_names:="[croprow_perception, croprow_controller]"

Parameters as Nav2's lifecycle_manager names them (``node_names``, ``autostart``) and services in the
spirit of its manage_nodes: ``~/startup`` (configure and activate) and ``~/shutdown`` (deactivate and
clean up, in reverse order), both std_srvs/Trigger. With autostart, a failed startup ends the process
with exit code 2 and one ``[FATAL] lifecycle: …`` line naming the node and the transition.

The managed nodes' services are called through a second, private node spun by the caller only, so a
~/startup callback can wait for the answers while the manager's own executor is inside it.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import rclpy
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger

from croprow_msgs_py import names
from croprow_msgs_py.config import setting
from croprow_msgs_py.errors import LifecycleError, StartupError
from croprow_msgs_py.node_main import SPIN_WAKE_S, ShutdownRequest, shut_down
from croprow_msgs_py.params import ParameterHandler

from .lifecycle import AFTER, INACTIVE, UNCONFIGURED, LifecycleSequence

TRANSITIONS = {"configure": Transition.TRANSITION_CONFIGURE, "activate": Transition.TRANSITION_ACTIVATE,
               "deactivate": Transition.TRANSITION_DEACTIVATE, "cleanup": Transition.TRANSITION_CLEANUP}
WAIT_STEP_S = 0.1  # s between looks for a node's services (a signal ends the wait)
GONE_WAIT_S = 1.0  # s a call waits for a service that was there and is not (a node that died)
RESEND_S = 5.0  # s without an answer before a lifecycle service is asked again


@dataclass(frozen=True)
class ManagerSettings:
    """The lifecycle manager's parameters (named as Nav2's lifecycle_manager names its own)."""

    node_names: tuple[str, ...] = setting(
        (names.PERCEPTION_NODE, names.CONTROLLER_NODE), "the managed nodes in start-up order (stopped in reverse); "
        "relative names resolve in the manager's namespace", live=False)
    autostart: bool = setting(True, "configure and activate node_names at start; false: wait for ~/startup",
                              live=False)
    transition_timeout_s: float = setting(
        60.0, "s to wait for each ChangeState and GetState answer (perception's configure loads the network)",
        1.0, 600.0, live=False)
    service_timeout_s: float = setting(60.0, "s to wait at startup for a node's lifecycle services to appear",
                                       0.0, 600.0, live=False)

    def __post_init__(self) -> None:
        if not self.node_names or not all(self.node_names):
            raise ValueError("node_names must name at least one node")
        if len(set(self.node_names)) != len(self.node_names):
            raise ValueError(f"node_names names a node twice: {list(self.node_names)}")


class RosLifecycleClient:
    """lifecycle.LifecycleClient over lifecycle_msgs ChangeState and GetState, on ``node``, which only this
    client spins (so that it may be called from inside another executor's callback)."""

    def __init__(self, node: Node, interrupted=None) -> None:
        self.node = node
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        self.interrupted = interrupted or (lambda: False)
        self._clients: dict[tuple[str, str], object] = {}

    def _client(self, srv_type, node_name: str, service: str):
        key = (node_name, service)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv_type, f"{node_name}/{service}")
        return self._clients[key]

    def wait(self, node: str, timeout_s: float) -> bool:
        clients = (self._client(ChangeState, node, "change_state"), self._client(GetState, node, "get_state"))
        end = time.monotonic() + timeout_s
        while not all(c.service_is_ready() for c in clients):
            if time.monotonic() >= end or self.interrupted():
                return False
            time.sleep(WAIT_STEP_S)
        return True

    def _call(self, client, request, timeout_s: float):
        if not client.service_is_ready() and not client.wait_for_service(timeout_sec=min(GONE_WAIT_S, timeout_s)):
            return None
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        if not future.done():
            client.remove_pending_request(future)
            return None
        return future.result()

    def state(self, node: str, timeout_s: float) -> str | None:
        # asked again after RESEND_S without an answer: right after discovery a server's answer can go to a
        # reply reader it has not matched yet, and is lost (seen on a busy 2-core machine)
        end = time.monotonic() + timeout_s
        while (left := end - time.monotonic()) > 0:
            answer = self._call(self._client(GetState, node, "get_state"), GetState.Request(), min(RESEND_S, left))
            if answer is not None:
                return answer.current_state.label
        return None

    def change(self, node: str, transition: str, timeout_s: float) -> bool | None:
        """The transition's success; an answer lost on the way back is read from the state the node is in."""
        request = ChangeState.Request(transition=Transition(id=TRANSITIONS[transition]))
        client = self._client(ChangeState, node, "change_state")
        end = time.monotonic() + timeout_s
        before = None
        while (left := end - time.monotonic()) > 0:
            answer = self._call(client, request, min(RESEND_S, left))
            if answer is not None:
                return bool(answer.success)
            now = self.state(node, max(end - time.monotonic(), 0.1))
            if now is None:
                return None
            if now == AFTER[transition]:
                return True  # done; its answer was lost
            if before is not None and now != before:
                return False  # it went elsewhere (an error state)
            before = now  # not started (the request was lost) or still in progress (configuring): ask again
        return None

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=0.0)
        self.node.destroy_node()


class LifecycleManagerNode(Node):
    """Starts its managed nodes (autostart) or on ~/startup, and deactivates them before it exits."""

    def __init__(self, interrupted=None) -> None:
        super().__init__(names.LIFECYCLE_MANAGER_NODE)
        self.params = ParameterHandler(self, {"node": (ManagerSettings, "")})
        s: ManagerSettings = self.params["node"]
        self.settings = s
        # a hidden node of its own (leading underscore), in the manager's namespace, without its remappings
        client_node = Node(f"_{self.get_name()}_client", namespace=self.get_namespace(), context=self.context,
                           use_global_arguments=False, start_parameter_services=False, enable_rosout=False)
        self.client = RosLifecycleClient(client_node, interrupted)
        self.sequence = LifecycleSequence(list(s.node_names), self.client, s.transition_timeout_s,
                                          s.service_timeout_s, interrupted)
        self.create_service(Trigger, "~/startup", self._on_startup)
        self.create_service(Trigger, "~/shutdown", self._on_shutdown)
        self.get_logger().info(f"managing {', '.join(s.node_names)}"
                               + ("" if s.autostart else "; call ~/startup to bring them up"))

    def startup(self) -> str:
        """Configure and activate every node in order (LifecycleError after rolling back)."""
        summary = self.sequence.startup()
        self.get_logger().info(f"lifecycle: {summary}")
        return summary

    def stop(self, target: str, why: str) -> tuple[str, list[str]]:
        summary, problems = self.sequence.stop(target)
        self.get_logger().info(f"{why}: {summary}")
        for problem in problems:
            self.get_logger().error(problem)
        return summary, problems

    def _on_startup(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        try:
            response.message, response.success = self.startup(), True
        except LifecycleError as exc:
            self.get_logger().error(f"lifecycle: {exc}")
            response.message, response.success = str(exc), False
        return response

    def _on_shutdown(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        summary, problems = self.stop(UNCONFIGURED, "~/shutdown")
        response.success, response.message = not problems, "; ".join([summary, *problems])
        return response

    def before_shutdown(self, why: str) -> None:
        """node_main's shutdown hook: every node deactivated, in reverse order (the controller's zero)."""
        self.stop(INACTIVE, f"shutting down ({why})")

    def close(self) -> None:
        self.client.close()


def main(argv: list[str] | None = None) -> int:
    """The manager's process: node_main's signal handling, the startup, spin, the stop on the way out."""
    rclpy.init(args=sys.argv if argv is None else argv, signal_handler_options=SignalHandlerOptions.NO)
    request = ShutdownRequest()
    node = None
    stop = True  # a failed startup has rolled back already: nothing left to stop
    try:
        node = LifecycleManagerNode(lambda: request.why is not None)
        if node.settings.autostart:
            try:
                node.startup()
            except LifecycleError as exc:
                if request.why is None:
                    stop = False
                    print(f"[FATAL] lifecycle: {exc}", file=sys.stderr, flush=True)
                    return 2
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while request.why is None and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_WAKE_S)
        return 0
    except StartupError as exc:
        print(f"[FATAL] {exc}", file=sys.stderr, flush=True)
        return 2
    except ParameterException as exc:
        print(f"[FATAL] parameter refused: {exc}", file=sys.stderr, flush=True)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        if node is not None:
            if stop:
                shut_down(node, request.why or "rclpy shut down")
            else:
                node.close()
                node.destroy_node()
        request.restore()
        rclpy.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main())
