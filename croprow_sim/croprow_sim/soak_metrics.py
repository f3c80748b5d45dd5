"""``croprow bench soak``'s figures without ROS: a process's resources from /proc, per-minute summaries,
growth fits, the verdict and the Markdown table."""
from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, field

import numpy as np

from croprow_msgs_py.config import setting

# the robot's processes: their growth decides the verdict (the simulator and this bench are reported only)
ROBOT_PROCESSES = ("perception", "controller")
METRICS = (("rss_mb", "RSS", "MB"), ("threads", "threads", ""), ("fds", "open fds", ""))


@dataclass(frozen=True)
class SoakLimits:
    """What a soak may show and still pass."""

    warmup_min: float = setting(1.0, "minutes at the start left out of the growth fits (caches, thread pools "
                                     "and the allocator's arenas fill)")
    rss_mb_per_min: float = setting(1.0, "largest RSS growth of a node process: the slope of a linear fit over "
                                         "the samples after the warm-up (MB/min)")
    threads_per_min: float = setting(0.2, "largest growth of a node process's thread count (slope, per minute)")
    fds_per_min: float = setting(0.2, "largest growth of a node process's open file descriptors (slope, per min)")
    rate_drop: float = setting(0.3, "largest drop of the last minute's answered frames per second below the first "
                                    "minute's (a fraction)")
    lateral_m: float = setting(0.3, "the robot has left its row beyond this offset from it (m)")

    def __post_init__(self) -> None:
        for name in ("warmup_min", "rss_mb_per_min", "threads_per_min", "fds_per_min", "lateral_m"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not 0 <= self.rate_drop <= 1:
            raise ValueError(f"rate_drop must be within 0..1, got {self.rate_drop}")

    def growth_limit(self, metric: str) -> float:
        return {"rss_mb": self.rss_mb_per_min, "threads": self.threads_per_min, "fds": self.fds_per_min}[metric]


def parse_status(text: str) -> dict[str, float]:
    """RSS (MB) and thread count from the text of /proc/PID/status."""
    out = {}
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key == "VmRSS":
            out["rss_mb"] = int(value.split()[0]) / 1024  # kB
        elif key == "Threads":
            out["threads"] = int(value)
    if set(out) != {"rss_mb", "threads"}:
        raise ValueError("no VmRSS and Threads in the status text")
    return out


def process_resources(pid: int) -> dict[str, float] | None:
    """RSS (MB), threads and open file descriptors of a live process; None when it is gone (Linux)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            res = parse_status(f.read())
        res["fds"] = len(os.listdir(f"/proc/{pid}/fd"))
    except (OSError, ValueError):
        return None
    return res


def load_average() -> float | None:
    """The machine's 1-minute load average (/proc/loadavg): a falling rate on a shared machine may be its."""
    try:
        with open("/proc/loadavg") as f:
            return float(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        return None


@dataclass
class Minute:
    """What one wall-clock minute of the soak saw."""

    frames: int = 0  # camera frames the simulator published
    lines: int = 0  # lines received this minute (a frame published as the minute ends is answered in the next)
    latencies_s: list = field(default_factory=list)  # frame published → its line received
    stops: list = field(default_factory=list)  # controller stop reasons that began
    driven_m: float = 0.0
    lateral_max_m: float = 0.0
    row_loops: int = 0

    def summary(self, index: int, seconds: float, resources: dict, load: float | None = None) -> dict:
        lat = np.array(self.latencies_s) * 1000
        pct = {f"latency_ms_p{q}": float(np.percentile(lat, q)) if lat.size else float("nan") for q in (50, 90, 99)}
        return {"minute": index, "seconds": seconds, "frames": self.frames, "lines": self.lines,
                "answered": self.lines / self.frames if self.frames else 0.0, "lines_per_s": self.lines / seconds,
                **pct, "driven_m": self.driven_m, "lateral_max_m": self.lateral_max_m, "row_loops": self.row_loops,
                "stops": list(self.stops), "load_avg": load, "processes": resources}


def slope_per_min(t_min: np.ndarray, values: np.ndarray) -> float:
    """The slope of a least-squares line through (minute, value); 0 with fewer than 3 samples or no spread."""
    if t_min.size < 3 or np.ptp(t_min) <= 0:
        return 0.0
    return float(np.polyfit(t_min, values, 1)[0])


def growth(samples: list[dict], warmup_min: float) -> dict:
    """Per process and metric: the slope per minute over the samples after ``warmup_min`` (all samples
    where fewer than 3 lie after it), and the first and last value of that window."""
    after = [s for s in samples if s["t_min"] >= warmup_min]
    window = after if len(after) >= 3 else samples
    out: dict = {}
    names = sorted({n for s in window for n in s["processes"]})
    for name in names:
        rows = [(s["t_min"], s["processes"][name]) for s in window if s["processes"].get(name)]
        if not rows:
            continue
        t = np.array([r[0] for r in rows])
        out[name] = {m: {"slope_per_min": slope_per_min(t, np.array([r[1][m] for r in rows], float)),
                         "first": rows[0][1][m], "last": rows[-1][1][m], "from_min": float(t[0]),
                         "to_min": float(t[-1])}
                     for m, _, _ in METRICS}
    return out


def verdict(minutes: list[dict], samples: list[dict], limits: SoakLimits) -> dict:
    """Pass or fail with one line per failure: growth of the robot's processes beyond the limits, a
    minute without answered frames, the rate's drop, controller stops, the robot off its row."""
    failures = []
    fits = growth(samples, limits.warmup_min)
    for name in ROBOT_PROCESSES:
        if name not in fits:
            failures.append(f"no resource samples of the {name} process")
            continue
        for metric, label, unit in METRICS:
            g = fits[name][metric]
            if g["slope_per_min"] > limits.growth_limit(metric):
                failures.append(f"{name} {label} grew {g['slope_per_min']:.2f}{' ' + unit if unit else ''}/min over "
                                f"minutes {g['from_min']:.1f}-{g['to_min']:.1f} ({g['first']:.0f} → {g['last']:.0f}; "
                                f"limit {limits.growth_limit(metric):g}/min)")
    for m in minutes:
        if m["lines"] == 0:
            failures.append(f"minute {m['minute']}: no frame answered ({m['frames']} camera frames)")
    if len(minutes) >= 2 and minutes[0]["lines_per_s"] > 0:
        ratio = minutes[-1]["lines_per_s"] / minutes[0]["lines_per_s"]
        if ratio < 1 - limits.rate_drop:
            loads = [minutes[i].get("load_avg") for i in (0, -1)]
            load = (f"; the machine's load average {loads[0]:.1f} → {loads[1]:.1f}"
                    if None not in loads else "")
            failures.append(f"the rate fell: {minutes[-1]['lines_per_s']:.1f} answered frames/s in the last minute, "
                            f"{minutes[0]['lines_per_s']:.1f} in the first ({ratio:.0%}; limit "
                            f"{1 - limits.rate_drop:.0%}{load})")
    stops = [s for m in minutes for s in m["stops"]]
    if stops:
        counts = {r: stops.count(r) for r in dict.fromkeys(stops)}
        failures.append("the controller stopped " + ", ".join(f"{r} ×{n}" for r, n in counts.items()))
    worst = max((m["lateral_max_m"] for m in minutes), default=0.0)
    if worst > limits.lateral_m:
        failures.append(f"the robot left its row: {worst:.2f} m off it (limit {limits.lateral_m:g} m)")
    return {"passed": not failures, "failures": failures, "growth": fits, "limits": asdict(limits)}


def fmt(value: float | None, spec: str) -> str:
    """``value`` formatted, n/a for None or NaN."""
    return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, spec)


def _resources(r: dict | None) -> str:
    return "gone" if not r else f"{r['rss_mb']:.0f} / {r['threads']:.0f} / {r['fds']:.0f}"


def markdown(result: dict) -> str:
    """The per-minute table, the growth fits and the verdict."""
    minutes, names = result["minutes"], result["processes"]
    head = ["minute", "frames", "answered", "answered/s", "latency p50 / p90 / p99 ms", "driven m (row loops)",
            "stops", "load avg"] + [f"{n} RSS MB / threads / fds" for n in names]
    out = [f"# croprow bench soak: {result['settings']['minutes']} min", "",
           f"{result['settings']['description']}", "",
           "| " + " | ".join(head) + " |", "|" + "---:|" * len(head)]
    for m in minutes:
        row = [str(m["minute"]), str(m["frames"]), f"{m['answered']:.0%} ({m['lines']})", f"{m['lines_per_s']:.1f}",
               " / ".join(fmt(m[f"latency_ms_p{q}"], ".0f") for q in (50, 90, 99)),
               f"{m['driven_m']:.1f} ({m['row_loops']})",
               ", ".join(m["stops"]) or "0", fmt(m.get("load_avg"), ".1f")] + \
            [_resources(m["processes"].get(n)) for n in names]
        out.append("| " + " | ".join(row) + " |")
    v = result["verdict"]
    out += ["", f"Growth after the first {v['limits']['warmup_min']:g} min (slope of a linear fit over the "
                f"samples every {result['settings']['sample_s']:g} s; limits for {', '.join(ROBOT_PROCESSES)}: "
                f"RSS {v['limits']['rss_mb_per_min']:g} MB/min, threads {v['limits']['threads_per_min']:g}/min, "
                f"fds {v['limits']['fds_per_min']:g}/min):", "",
            "| process | RSS MB/min | threads/min | fds/min |", "|---|---:|---:|---:|"]
    for n in names:
        g = v["growth"].get(n)
        if g:
            out.append(f"| {n} | " + " | ".join(f"{g[k]['slope_per_min']:+.2f} ({g[k]['first']:.0f} → "
                                                 f"{g[k]['last']:.0f})" for k, _, _ in METRICS) + " |")
    out += ["", "Verdict: " + ("PASS" if v["passed"] else "FAIL")]
    out += [f"- {f}" for f in v["failures"]]
    return "\n".join(out) + "\n"
