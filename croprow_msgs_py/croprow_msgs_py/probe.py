"""A side participant for tools and tests: own rclpy context, node spinning in a thread."""
from __future__ import annotations

import threading
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor


class Probe:
    """Publish, record messages with receive times, and wait for conditions."""

    def __init__(self, name: str = "croprow_probe", parameter_overrides=None) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context, start_parameter_services=False,
                                      parameter_overrides=parameter_overrides or [])
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.records: dict[tuple, list] = {}  # (topic, raw, clock) → [(receive time, message)]
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except Exception:  # the context went away during shutdown
            pass

    def record(self, msg_type, topic: str, qos, clock: str = "monotonic", raw: bool = False) -> list:
        """Subscribe and keep (receive time, message) pairs; clock 'monotonic' or 'wall'; ``raw``:
        the serialized bytes instead of the message (no deserialisation in rclpy). Recording a topic
        again the same way returns the same list (a second subscription would store every message twice)."""
        key = (topic, raw, clock)
        if key in self.records:
            return self.records[key]
        store = self.records[key] = []
        now = time.monotonic if clock == "monotonic" else time.time
        self.node.create_subscription(msg_type, topic, lambda m: store.append((now(), m)), qos, raw=raw)
        return store

    def wait_for(self, cond, timeout: float, what: str = "condition") -> None:
        """Poll ``cond()`` until true; AssertionError naming ``what`` after ``timeout`` s."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if cond():
                return
            time.sleep(0.02)
        raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
        self._thread.join(timeout=2)

    def __enter__(self) -> "Probe":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
