"""One graph session for tools and tests: environment, domain, node processes, readiness, stop.

``croprow experiment``, ``croprow bench graph`` and the test fixtures all start croprow nodes as
separate processes over real DDS through this, with one log sink for the nodes' output.
"""
from __future__ import annotations

import os
import threading
import time
from collections import deque
from pathlib import Path
from typing import Callable

from croprow_msgs_py.errors import GraphError
from croprow_msgs_py.plugins import node_module

from .dds import CROPROW_DDS_VARIABLES, graph_environment
from .launcher import Graph, NodeSpec

# what in-process participants (probes, an embedded sim node) must share with the node processes
_SHARED_ENV = (*CROPROW_DDS_VARIABLES, "ROS_DOMAIN_ID")


class LogSink:
    """Where the nodes' prefixed output goes: the last ``keep`` lines in memory, and a file if given."""

    def __init__(self, path: Path | None = None, keep: int = 4000) -> None:
        self._lines: deque[str] = deque(maxlen=keep)
        self._file = open(path, "w") if path is not None else None
        self._lock = threading.Lock()

    def write(self, text: str) -> None:
        with self._lock:
            self._lines.append(text)
            if self._file is not None:
                self._file.write(text)
                self._file.flush()

    def flush(self) -> None:
        pass

    def text(self) -> str:
        with self._lock:
            return "".join(self._lines)

    def tail(self, lines: int = 40) -> str:
        return "".join(self.text().splitlines(keepends=True)[-lines:])

    def close(self) -> None:
        if self._file is not None:
            self._file.close()


def node(name: str, ros_args: list[str] | None = None, **kwargs) -> NodeSpec:
    """The NodeSpec of an installed croprow node (perception, controller, sim, replay)."""
    return NodeSpec(name, node_module(name), ros_args=list(ros_args or []), **kwargs)


def private_domain(base: int = 150, span: int = 50) -> int:
    """A ROS domain of this process's own, so a benchmark never joins a robot's running graph."""
    return base + os.getpid() % span


class GraphSession:
    """Node processes on one DDS domain (``domain_id``, else $ROS_DOMAIN_ID, else a private one)."""

    def __init__(self, nodes: list[NodeSpec], log: LogSink | None = None, domain_id: int | None = None,
                 dds: str = "loopback") -> None:
        if domain_id is None:
            domain_id = int(os.environ["ROS_DOMAIN_ID"]) if os.environ.get("ROS_DOMAIN_ID") else private_domain()
        self.domain_id = domain_id
        self.env = graph_environment(dds, domain_id)
        os.environ.update({k: self.env[k] for k in _SHARED_ENV if k in self.env})
        self.log = log or LogSink()
        self.graph = Graph(nodes, self.env, out=self.log)
        self._probes: list = []

    def start(self) -> "GraphSession":
        self.graph.start()
        return self

    def probe(self, name: str):
        """A side participant on the session's domain, closed by ``stop``."""
        from croprow_msgs_py.probe import Probe

        p = Probe(name)
        self._probes.append(p)
        return p

    def check(self) -> None:
        """GraphError (with the log's tail) when a node has died."""
        died = self.graph.poll()
        if died:
            raise GraphError(f"the {died[0]} node exited with code {died[1]}; its output:\n{self.log.tail()}")

    def wait_until(self, cond: Callable[[], bool], timeout: float, what: str) -> None:
        """Poll ``cond()`` until true; GraphError naming ``what`` after ``timeout`` s or when a node died."""
        end = time.monotonic() + timeout
        while not cond():
            self.check()
            if time.monotonic() > end:
                raise GraphError(f"timed out after {timeout:.0f} s waiting for {what}; the nodes said:\n"
                                 f"{self.log.tail()}")
            time.sleep(0.05)

    def stop(self) -> None:
        for p in self._probes:
            p.close()
        self._probes.clear()
        self.graph.stop()
        self.log.close()

    def __enter__(self) -> "GraphSession":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
