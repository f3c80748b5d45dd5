"""Process entry for every croprow node: init, spin, and one shutdown path on Ctrl-C/SIGINT and SIGTERM.

rclpy's own signal handlers shut the context down inside the signal, after which no node can publish:
a controller could not say "zero velocity" on its way out. So the handlers here only ask the spin loop
to end; the node's ``before_shutdown(why)`` hook then runs with the context still valid (the controller
publishes its zero and waits for it to be acknowledged), then ``close()``, then rclpy shuts down.

Perception and the controller are lifecycle nodes: ``transition`` runs their transition steps,
``bring_up`` configures and activates one that is not managed by a lifecycle manager.
"""
from __future__ import annotations

import signal
import sys
import threading
import traceback
from typing import Callable

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from .errors import StartupError  # noqa: E402  (re-exported for the nodes)

# the longest a signal waits for the spin loop (Python runs its handlers between callbacks)
SPIN_WAKE_S = 0.1


class ShutdownRequest:
    """SIGINT/SIGTERM set ``why``; a second signal gets the default action (a stuck shutdown can be forced)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.why: str | None = None
        self._installed = threading.current_thread() is threading.main_thread()
        if self._installed:
            for sig in self.SIGNALS:
                signal.signal(sig, self._on_signal)

    def _on_signal(self, signum, _frame) -> None:
        self.why = signal.Signals(signum).name
        for sig in self.SIGNALS:
            signal.signal(sig, signal.SIG_DFL if sig == signal.SIGTERM else signal.default_int_handler)

    def restore(self) -> None:
        if self._installed:
            for sig in self.SIGNALS:
                signal.signal(sig, signal.SIG_DFL if sig == signal.SIGTERM else signal.default_int_handler)


def transition(node, name: str, step: Callable[[], None]):
    """Run lifecycle transition ``name`` of ``node``: SUCCESS; FAILURE when ``step`` raises StartupError
    (a model that does not load: the node stays as it was); ERROR with the traceback in the log when it
    raises anything else (rclpy would drop it unseen). ``node.transition_error`` keeps the last reason."""
    from rclpy.lifecycle import TransitionCallbackReturn

    try:
        step()
    except StartupError as exc:
        node.transition_error = str(exc)
        if not getattr(node, "bringing_up", False):  # bring_up's StartupError says it once, as [FATAL]
            node.get_logger().error(f"{name} failed: {exc}")
        return TransitionCallbackReturn.FAILURE
    except Exception as exc:
        node.transition_error = f"{name}: {type(exc).__name__}: {exc}"
        node.get_logger().error(f"{name} failed: {type(exc).__name__}: {exc}\n{traceback.format_exc()}")
        return TransitionCallbackReturn.ERROR
    return TransitionCallbackReturn.SUCCESS


class ManagedSteps:
    """A croprow lifecycle node's callbacks as its own steps, each run through ``transition``: ``_configure``,
    ``_activate``, ``_deactivate``, ``_drop`` (cleanup), ``_shut_down`` and ``_recover`` (after a failed
    transition), the last two ``_drop`` unless the node says otherwise. Listed before LifecycleNode."""

    def on_configure(self, state):
        return transition(self, "configure", self._configure)

    def on_activate(self, state):
        return transition(self, "activate", self._activate)

    def on_deactivate(self, state):
        return transition(self, "deactivate", self._deactivate)

    def on_cleanup(self, state):
        return transition(self, "cleanup", self._drop)

    def on_shutdown(self, state):
        return transition(self, "shutdown", self._shut_down)

    def on_error(self, state):
        return transition(self, "error processing", self._recover)

    def _shut_down(self) -> None:
        self._drop()

    def _recover(self) -> None:
        self._drop()

    def destroy_entities(self, entities: list) -> None:
        """Destroy the publishers, subscriptions, services and timers a configure step created."""
        for entity in entities:
            for destroy in (self.destroy_publisher, self.destroy_subscription, self.destroy_service,
                            self.destroy_timer):
                if destroy(entity):
                    break


def bring_up(node) -> None:
    """The unmanaged start of a lifecycle node: configure and activate it now (StartupError if refused)."""
    from rclpy.lifecycle import TransitionCallbackReturn

    node.bringing_up = True
    try:
        for name, trigger in (("configure", node.trigger_configure), ("activate", node.trigger_activate)):
            if trigger() != TransitionCallbackReturn.SUCCESS:
                raise StartupError(getattr(node, "transition_error", "") or f"{node.get_name()}: {name} failed")
    finally:
        node.bringing_up = False


def shut_down(node, why: str) -> None:
    """The one way a croprow node ends: ``before_shutdown(why)`` while rclpy still runs, ``close()``,
    destroy. An error in the hook is printed, never hides the rest of the shutdown."""
    hook = getattr(node, "before_shutdown", None)
    if hook is not None and rclpy.ok():
        try:
            hook(why)
        except Exception as exc:  # the process is ending: report and go on closing
            print(f"[ERROR] {type(node).__name__}.before_shutdown: {type(exc).__name__}: {exc}", file=sys.stderr,
                  flush=True)
    close = getattr(node, "close", None)
    if close:
        close()
    node.destroy_node()


def run_node(factory: Callable[[], object], argv: list[str] | None = None) -> int:
    """Create the node from ``factory`` and spin it until SIGINT/SIGTERM; returns the process exit code.

    A single-threaded executor on purpose: every croprow callback is short (slow work runs on the
    node's own thread), and rclpy's MultiThreadedExecutor busy-waits on one core while a callback
    is in flight, holding the GIL the worker threads need (measured: 0.2–0.9 s stalls of the U-Net).
    """
    rclpy.init(args=sys.argv if argv is None else argv, signal_handler_options=SignalHandlerOptions.NO)
    request = ShutdownRequest()
    node = None
    why = "unexpected error"
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while request.why is None and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_WAKE_S)
        why = request.why or "rclpy shut down"
        return 0
    except StartupError as exc:
        print(f"[FATAL] {exc}", file=sys.stderr, flush=True)
        return 2
    except ParameterException as exc:  # a --ros-args value of the wrong type or out of range, refused by rclpy
        print(f"[FATAL] parameter refused: {exc}", file=sys.stderr, flush=True)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        why = request.why or "interrupted"
        return 0
    finally:
        if node is not None:
            shut_down(node, request.why or why)
        request.restore()
        rclpy.try_shutdown()
