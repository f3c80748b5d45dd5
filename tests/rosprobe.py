"""A test-side rclpy participant: publish, record with receive times, wait for conditions."""
from __future__ import annotations

import threading
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor


class Probe:
    """Own context + node spinning in a background thread."""

    def __init__(self, name: str = "croprow_test_probe") -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.records: dict[str, list] = {}
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except Exception:  # shutdown races
            pass

    def record(self, msg_type, topic: str, qos) -> list:
        """Subscribe and keep (monotonic receive time, message) pairs."""
        store = self.records.setdefault(topic, [])
        self.node.create_subscription(msg_type, topic, lambda m: store.append((time.monotonic(), m)), qos)
        return store

    def wait_for(self, cond, timeout: float, what: str = "condition") -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if cond():
                return
            time.sleep(0.05)
        raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
        self._thread.join(timeout=2)
