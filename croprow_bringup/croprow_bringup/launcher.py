"""Process launcher (our ros2 launch): one process per node, prefixed output, clean shutdown."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from croprow_msgs_py.errors import ConfigError

from .dds import graph_environment

RESPAWN_DELAY = 1.0  # s between a node's death and its restart
KEEP_LINES = 200  # of each process's output, for what the launcher reports after it ended


@dataclass
class NodeSpec:
    """One process of the graph."""

    name: str  # short label for output prefixes
    module: str  # python -m MODULE
    args: list[str] = field(default_factory=list)  # arguments before --ros-args
    ros_args: list[str] = field(default_factory=list)  # after --ros-args
    required: bool = True  # its death stops the whole graph (once its respawns are used up)
    respawn: int = 0  # restart it this many times at most when it dies (then it counts as dead)
    ends_graph: bool = False  # when it exits, the graph stops (bag replay: done when the bag is)
    stops_first: bool = False  # stopped (and waited for) before the others: the lifecycle manager deactivates them
    respawn_ros_args: list[str] | None = None  # ros_args of a restart, when they differ (a managed node: unmanaged)

    def command(self, respawned: bool = False) -> list[str]:
        cmd = [sys.executable, "-u", "-m", self.module, *self.args]
        ros_args = self.respawn_ros_args if respawned and self.respawn_ros_args is not None else self.ros_args
        if ros_args:
            cmd += ["--ros-args", *ros_args]
        return cmd


def _die_with_parent() -> None:
    """In the child: get SIGTERM when the launcher dies, so no node outlives it (Linux)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _pump(stream, prefix: str, out, lines: deque, watch) -> None:
    for raw in iter(stream.readline, b""):
        line = raw.decode(errors="replace").rstrip()
        lines.append(line)
        out.write(f"[{prefix}] {line}\n")
        said = watch(prefix, line) if watch is not None else None
        if said:
            out.write(f"[launch] {said}\n")
        out.flush()


class Graph:
    """Starts NodeSpecs as subprocesses and supervises them.

    ``watch(name, line)``, called with each line of output, may return a line for the launcher to say;
    ``lines[name]`` keeps a process's last lines, ``ended`` the (name, exit code) that stopped the graph."""

    def __init__(self, nodes: list[NodeSpec], env: dict | None = None, out=sys.stdout,
                 watch: Callable[[str, str], str | None] | None = None) -> None:
        self.nodes = nodes
        self.env = env if env is not None else graph_environment()
        self.out = out
        self.watch = watch
        self.procs: dict[str, subprocess.Popen] = {}
        self.lines: dict[str, deque] = {}
        self.ended: tuple[str, int] | None = None
        self.respawns: dict[str, int] = {}
        self._respawn_at: dict[str, float] = {}
        self._stopping = False

    def _spawn(self, spec: NodeSpec, respawned: bool = False) -> None:
        command = spec.command(respawned)
        proc = subprocess.Popen(command, env=self.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True,
                                preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)
        self.procs[spec.name] = proc
        lines = self.lines.setdefault(spec.name, deque(maxlen=KEEP_LINES))
        threading.Thread(target=_pump, args=(proc.stdout, spec.name, self.out, lines, self.watch),
                         daemon=True).start()
        self.out.write(f"[launch] started {spec.name} (pid {proc.pid}): {' '.join(command)}\n")

    def start(self) -> None:
        for spec in self.nodes:
            self._spawn(spec)

    def poll(self) -> tuple[str, int] | None:
        """(name, exit code) of a required node that ended and may not respawn, if any.

        A node with respawns left is started again RESPAWN_DELAY s after it died (bounded: at most
        ``spec.respawn`` times, so a node that cannot start does not loop forever).
        """
        now = time.monotonic()
        for spec in self.nodes:
            code = self.procs[spec.name].poll()
            if code is None or self._stopping:
                continue
            used = self.respawns.get(spec.name, 0)
            if used < spec.respawn:
                if spec.name not in self._respawn_at:
                    self._respawn_at[spec.name] = now + RESPAWN_DELAY
                    self.out.write(f"[launch] {spec.name} exited with code {code}; respawning "
                                   f"({used + 1}/{spec.respawn}) in {RESPAWN_DELAY:.0f} s\n")
                if now >= self._respawn_at[spec.name]:
                    del self._respawn_at[spec.name]
                    self.respawns[spec.name] = used + 1
                    self._spawn(spec, respawned=True)
                continue
            if spec.required or spec.ends_graph:
                return spec.name, code
        return None

    def stop(self, timeout: float = 8.0) -> None:
        """SIGINT every process, then SIGTERM, then SIGKILL after ``timeout``; the ``stops_first`` ones
        before the others (the lifecycle manager deactivates the nodes while they still run)."""
        self._stopping = True
        first = [self.procs[s.name] for s in self.nodes if s.stops_first and s.name in self.procs]
        if any(p.poll() is None for p in first):
            self._signal(first, timeout)
        self._signal(list(self.procs.values()), timeout)

    def _signal(self, procs: list[subprocess.Popen], timeout: float) -> None:
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 2.0), (signal.SIGKILL, 1.0)):
            alive = [p for p in procs if p.poll() is None]
            if not alive:
                return
            for p in alive:
                try:
                    os.killpg(p.pid, sig)
                except ProcessLookupError:
                    pass
            end = time.monotonic() + wait
            while time.monotonic() < end and any(p.poll() is None for p in alive):
                time.sleep(0.05)

    def run(self, duration: float | None = None) -> int:
        """Start, supervise until Ctrl-C/SIGTERM, ``duration`` s, or a node's death; returns exit code."""
        stop = threading.Event()
        previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
        code = 0
        try:
            self.start()
            t0 = time.monotonic()
            while not stop.is_set():
                died = self.poll()
                if died:
                    name, rc = died
                    finished = rc == 0 and next(s for s in self.nodes if s.name == name).ends_graph
                    self.out.write(f"[launch] {name} {'finished' if finished else f'exited with code {rc}'}; "
                                   "stopping the graph\n")
                    if finished:
                        stop.wait(1.0)  # the last frames' answers are still on their way
                    code = 0 if finished else (rc or 1)
                    self.ended = died
                    break
                if duration is not None and time.monotonic() - t0 >= duration:
                    break
                stop.wait(0.1)
        finally:
            self.stop()
            for s, h in previous.items():
                signal.signal(s, h)
        self.out.write(f"[launch] all nodes stopped (exit code {code})\n")
        return code


def param_file_args(path: Path | None) -> list[str]:
    """``--params-file FILE`` after validating that FILE exists and is ROS-parameter YAML."""
    if path is None:
        return []
    import yaml

    if not path.is_file():
        raise ConfigError(f"params file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"params file {path} is not valid YAML: {exc}") from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) and "ros__parameters" in v for v in data.values()):
        raise ConfigError(f"params file {path} must map node names (or /**) to 'ros__parameters:'")
    return ["--params-file", str(path.resolve())]
