"""Where the CPU went while a benchmark ran: the machine's shares (busy, idle, stolen by the hypervisor)
from /proc/stat and the cores each process used (no ROS; Linux, else the figures are None).

Why: on a shared virtual machine the hypervisor can take a large share of the CPU ('steal' in vmstat)
while a benchmark runs, and the node under test then gets less than the cores it seems to have; a
benchmark that does not say so blames the software for the machine."""
from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

# /proc/stat's cpu line: user nice system idle iowait irq softirq steal (guest time is inside user)
_FIELDS = ("user", "nice", "system", "idle", "iowait", "irq", "softirq", "steal")


def parse_proc_stat(text: str) -> dict[str, int]:
    """The aggregate ``cpu`` line of /proc/stat as clock ticks per field (missing fields are 0)."""
    for line in text.splitlines():
        parts = line.split()
        if parts and parts[0] == "cpu":
            values = [int(v) for v in parts[1:1 + len(_FIELDS)]]
            return dict(zip(_FIELDS, values + [0] * (len(_FIELDS) - len(values))))
    raise ValueError("no aggregate 'cpu' line in /proc/stat")


def machine_shares(before: dict[str, int], after: dict[str, int]) -> dict[str, float]:
    """Shares of all cores' time between two /proc/stat readings: busy, idle (iowait included), steal."""
    d = {k: after[k] - before[k] for k in _FIELDS}
    total = sum(d.values())
    if total <= 0:
        return {"busy": float("nan"), "idle": float("nan"), "steal": float("nan")}
    idle = d["idle"] + d["iowait"]
    return {"busy": (total - idle - d["steal"]) / total, "idle": idle / total, "steal": d["steal"] / total}


def parse_cpuinfo(text: str) -> str | None:
    """The processor's name and its widest vector instructions from /proc/cpuinfo ('AMD EPYC, AVX2').

    Why: a virtual machine can move between hosts of very different speeds (a Xeon with AVX-512 and an AMD
    EPYC with AVX2 ran the same code at a third of each other's speed), and a figure without its host misleads."""
    name, flags = None, set()
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "model name" and name is None:
            name = " ".join(value.split())
        elif key == "flags" and not flags:
            flags = set(value.split())
    if name is None:
        return None
    vector = next((v.upper() for v in ("avx512f", "avx2", "avx") if v in flags), None)
    return f"{name}, {vector.replace('AVX512F', 'AVX-512')}" if vector else name


def _read_host() -> str | None:
    try:
        return parse_cpuinfo(Path("/proc/cpuinfo").read_text())
    except OSError:
        return None


def _read_machine() -> dict[str, int] | None:
    try:
        return parse_proc_stat(Path("/proc/stat").read_text())
    except (OSError, ValueError):
        return None


def process_cpu_seconds(pid: int) -> float | None:
    """User + system CPU seconds of a live process (its threads included), None if unreadable."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime (fields 14, 15)


def reference_ms(repeats: int = 3) -> float:
    """The fastest of ``repeats`` runs of a fixed pure-Python loop, in ms: the machine's own speed now.

    Why: a virtual machine's speed can change within an hour (this loop and every stage of ``croprow bench
    perception`` with it) while /proc/stat shows no steal; a benchmark that times this before and after
    says whether the machine changed under it."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        sum(range(1_000_000))
        best = min(best, time.perf_counter() - t0)
    return best * 1000


@dataclass
class CpuMeter:
    """Start it, run the workload, ``read()``: the machine's shares and each named live process's cores
    (CPU seconds per wall second) over the interval, and the reference loop's time at both ends."""

    pids: dict[str, int]

    def __post_init__(self) -> None:
        self._reference = reference_ms()
        self._t = time.monotonic()
        self._machine = _read_machine()
        self._procs = {name: process_cpu_seconds(pid) for name, pid in self.pids.items()}

    def read(self) -> dict:
        wall = max(time.monotonic() - self._t, 1e-9)
        machine = _read_machine()
        out: dict = {"cores": os.cpu_count(), "host": _read_host()}
        out.update({k: None for k in ("busy", "idle", "steal")} if machine is None or self._machine is None
                   else machine_shares(self._machine, machine))
        for name, pid in self.pids.items():
            now, then = process_cpu_seconds(pid), self._procs[name]
            out[f"{name}_cores"] = None if now is None or then is None else (now - then) / wall
        out["reference_ms"] = [self._reference, reference_ms()]  # at the start, at the end
        return out


def describe(cpu: dict) -> str:
    """One line on where the CPU went (cores used per process, the machine's shares)."""
    procs = ", ".join(f"{k[:-6]} {v:.2f}" for k, v in cpu.items() if k.endswith("_cores") and v is not None)
    host = f" [{cpu['host']}]" if cpu.get("host") else ""
    ref = cpu.get("reference_ms")
    if ref:
        host += f"; a reference Python loop {ref[0]:.0f} → {ref[1]:.0f} ms (the machine's speed, start → end)"
    if cpu.get("steal") is None:
        return f"CPU cores used: {procs}{host}"
    return (f"CPU cores used: {procs} (of {cpu['cores']}); machine {cpu['busy']:.0%} busy, {cpu['idle']:.0%} idle, "
            f"{cpu['steal']:.0%} taken by the hypervisor (steal){host}")
