"""Process entry for every croprow node: init, spin, clean shutdown on Ctrl-C/SIGTERM."""
from __future__ import annotations

import sys
from typing import Callable

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from .errors import StartupError  # noqa: E402  (re-exported for the nodes)


def run_node(factory: Callable[[], object], argv: list[str] | None = None) -> int:
    """Create the node from ``factory`` and spin it; returns the process exit code.

    A single-threaded executor on purpose: every croprow callback is short (slow work runs on the
    node's own thread), and rclpy's MultiThreadedExecutor busy-waits on one core while a callback
    is in flight, holding the GIL the worker threads need (measured: 0.2–0.9 s stalls of the U-Net).
    """
    rclpy.init(args=sys.argv if argv is None else argv)  # rclpy's own handlers cover SIGINT and SIGTERM
    node = None
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
        return 0
    except StartupError as exc:
        print(f"[FATAL] {exc}", file=sys.stderr, flush=True)
        return 2
    except ParameterException as exc:  # a --ros-args value of the wrong type or out of range, refused by rclpy
        print(f"[FATAL] parameter refused: {exc}", file=sys.stderr, flush=True)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
