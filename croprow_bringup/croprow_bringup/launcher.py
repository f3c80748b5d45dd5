"""Process launcher (our ros2 launch): one process per node, prefixed output, clean shutdown."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from croprow_msgs_py.errors import ConfigError

from .dds import graph_environment

RESPAWN_DELAY = 1.0  # s between a node's death and its restart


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

    def command(self) -> list[str]:
        cmd = [sys.executable, "-u", "-m", self.module, *self.args]
        if self.ros_args:
            cmd += ["--ros-args", *self.ros_args]
        return cmd


def _die_with_parent() -> None:
    """In the child: get SIGTERM when the launcher dies, so no node outlives it (Linux)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _pump(stream, prefix: str, out) -> None:
    for raw in iter(stream.readline, b""):
        out.write(f"[{prefix}] {raw.decode(errors='replace').rstrip()}\n")
        out.flush()


class Graph:
    """Starts NodeSpecs as subprocesses and supervises them."""

    def __init__(self, nodes: list[NodeSpec], env: dict | None = None, out=sys.stdout) -> None:
        self.nodes = nodes
        self.env = env if env is not None else graph_environment()
        self.out = out
        self.procs: dict[str, subprocess.Popen] = {}
        self.respawns: dict[str, int] = {}
        self._respawn_at: dict[str, float] = {}
        self._stopping = False

    def _spawn(self, spec: NodeSpec) -> None:
        proc = subprocess.Popen(spec.command(), env=self.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True,
                                preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)
        self.procs[spec.name] = proc
        threading.Thread(target=_pump, args=(proc.stdout, spec.name, self.out), daemon=True).start()
        self.out.write(f"[launch] started {spec.name} (pid {proc.pid}): {' '.join(spec.command())}\n")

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
                    self._spawn(spec)
                continue
            if spec.required or spec.ends_graph:
                return spec.name, code
        return None

    def stop(self, timeout: float = 8.0) -> None:
        """SIGINT every process, then SIGTERM, then SIGKILL after ``timeout``."""
        self._stopping = True
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 2.0), (signal.SIGKILL, 1.0)):
            alive = [p for p in self.procs.values() if p.poll() is None]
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
