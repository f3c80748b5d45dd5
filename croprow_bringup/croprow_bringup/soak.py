"""``croprow bench soak``: the armed graph driving in the simulator for N minutes, watched for leaks,
slow-downs and stops.

Perception and controller run as their own processes on simulated time, as ``croprow launch sim`` starts
them; the simulator node runs in this process (``SimHarness``) on the default field, whose rows run on
past ``row_length``, with ``loop_row``: at ``row_length`` the robot is moved back to the row's start, its
offset and heading to the row kept, odometry and clock going on — an endless row.
"""
from __future__ import annotations

import json
import os
import sys
import threading
import time
from pathlib import Path

from croprow_msgs_py.errors import ConfigError, GraphError
from croprow_msgs_py.mission_msg import MissionMessageError, decode_mission, mission_message_type
from croprow_sim.soak_metrics import Minute, SoakLimits, fmt, load_average, markdown, process_resources, verdict

SAMPLE_S = 5.0  # seconds between readings of the processes' resources


class _Recorder:
    """Frames, lines, stops and the robot's progress, bucketed into the current minute (callbacks run
    in the simulator's and the probe's threads)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.minute = Minute()
        self.measuring = False
        self.published: dict[tuple[int, int], float] = {}  # frame stamp → monotonic time it went out
        self.stop_reason = ""
        self.any_line = threading.Event()

    def on_published(self, stamp: tuple[int, int]) -> None:
        with self.lock:
            self.published[stamp] = time.monotonic()
            if self.measuring:
                self.minute.frames += 1

    def on_line(self, msg) -> None:
        now = time.monotonic()
        with self.lock:
            sent = self.published.pop((msg.header.stamp.sec, msg.header.stamp.nanosec), None)
            if sent is not None:
                self.any_line.set()
                if self.measuring:
                    self.minute.lines += 1
                    self.minute.latencies_s.append(now - sent)

    def on_mission(self, msg) -> None:
        try:
            reason = decode_mission(msg).get("stop_reason", "") or ""
        except MissionMessageError:
            return
        with self.lock:
            if reason and reason != self.stop_reason and self.measuring:
                self.minute.stops.append(reason)
            self.stop_reason = reason

    def on_frame(self, truth, found) -> None:
        with self.lock:
            if self.measuring:
                self.minute.lateral_max_m = max(self.minute.lateral_max_m, abs(truth.lateral))

    def take(self) -> Minute:
        """The minute so far, and a new one from now; frames never answered are forgotten after 10 s."""
        now = time.monotonic()
        with self.lock:
            done, self.minute = self.minute, Minute()
            self.published = {k: t for k, t in self.published.items() if now - t < 10.0}
        return done


def _check_scenario(scenario: str | None, overrides: list[str]):
    from croprow_sim.scenario import load_scenario

    sc = load_scenario(scenario, list(overrides))
    if sc.field.row_extension <= 0:
        raise ConfigError(f"bench soak needs rows that run on past row_length (field.row_extension > 0); "
                          f"scenario {sc.name} has rows that end")
    return sc


def run_soak(minutes: float, out: Path, scenario: str | None = None, overrides: list[str] | None = None,
             limits: SoakLimits = SoakLimits(), realtime: bool = False, perception_args: list[str] | None = None,
             controller_args: list[str] | None = None, sample_s: float = SAMPLE_S, log=sys.stderr) -> dict:
    """Drive for ``minutes``; write OUT/soak.json, soak.md and graph.log; return the result (with its
    verdict). ``realtime``: the simulator publishes at the camera's rate whether or not perception keeps
    up (else lockstep: each frame waits for its answer)."""
    from croprow_msgs_py import names, qos
    from croprow_msgs_py.line_msg import line_message_type

    from .experiment import SimHarness

    if not minutes > 0:
        raise ConfigError("--duration must be > 0")
    sc = _check_scenario(scenario, overrides or [])
    out.mkdir(parents=True, exist_ok=True)
    rec = _Recorder()
    result_minutes: list[dict] = []
    samples: list[dict] = []
    sim_settings = {"loop_row": True, "lockstep": not realtime}
    died = ""
    with SimHarness(out, scenario, overrides, controller_args, perception_args, False, sim_settings) as h:
        probe = h.session.probe("croprow_bench_soak")
        probe.node.create_subscription(line_message_type(), names.LINE, rec.on_line, qos.RESULT)
        probe.node.create_subscription(mission_message_type(), names.MISSION, rec.on_mission, qos.LATCHED)
        sim = h.sim
        sim.on_published, sim.on_frame = rec.on_published, rec.on_frame
        pids = {name: proc.pid for name, proc in h.session.graph.procs.items()} | {"sim (this process)": os.getpid()}
        sim.start()
        h.session.wait_until(lambda: rec.any_line.is_set() and sim.sim.robot.state.v > 0.1, 600,
                             "the first answered frame and the robot driving")
        print(f"soak: driving; {minutes:g} min from now (lockstep {'off' if realtime else 'on'}), "
              f"figures each minute", file=log)
        with rec.lock:
            rec.measuring = True
            rec.minute = Minute()
        t0 = minute_start = next_sample = time.monotonic()
        end = t0 + minutes * 60
        odo, loops = sim.sim.odometer, sim.row_loops
        while True:
            now = time.monotonic()
            if now >= next_sample:
                samples.append({"t_min": (now - t0) / 60,
                                "processes": {n: process_resources(pid) for n, pid in pids.items()}})
                next_sample += sample_s
            minute_end = min(minute_start + 60, end)
            if now >= minute_end:
                m = rec.take()
                m.driven_m, odo = sim.sim.odometer - odo, sim.sim.odometer
                m.row_loops, loops = sim.row_loops - loops, sim.row_loops
                resources = {n: process_resources(pid) for n, pid in pids.items()}
                result_minutes.append(m.summary(len(result_minutes) + 1, now - minute_start, resources,
                                                load_average()))
                print(_progress(result_minutes[-1], minutes), file=log, flush=True)
                minute_start = now
                if now >= end:
                    break
            try:
                h.session.check()
            except GraphError as exc:  # a node died: the minutes so far are still written, and fail
                died = str(exc).splitlines()[0]
                print(f"soak: {died}", file=log)
                break
            time.sleep(max(0.0, min(0.2, next_sample - now, minute_end - now)))
        with rec.lock:
            rec.measuring = False
    description = (f"Scenario {sc.name} ({sc.camera.width}x{sc.camera.height} @ {sc.camera.rate:g} Hz, rows of "
                   f"{sc.field.row_length:g} m looped), perception + controller armed on sim time, lockstep "
                   f"{'off' if realtime else 'on'}; {os.cpu_count()} CPUs; Python {sys.version.split()[0]}.")
    result = {"settings": {"minutes": minutes, "scenario": sc.name, "scenario_set": list(overrides or []),
                           "realtime": realtime, "sample_s": sample_s, "perception_args": list(perception_args or []),
                           "controller_args": list(controller_args or []), "description": description},
              "processes": list(pids), "minutes": result_minutes, "samples": samples}
    result["verdict"] = verdict(result_minutes, samples, limits)
    if died:
        result["verdict"]["passed"] = False
        result["verdict"]["failures"].insert(0, died)
    (out / "soak.json").write_text(json.dumps(result, indent=1))
    (out / "soak.md").write_text(markdown(result))
    return result


def _progress(m: dict, total: float) -> str:
    procs = "; ".join(f"{n} {r['rss_mb']:.0f} MB {r['threads']:.0f} thr {r['fds']:.0f} fds" if r else f"{n} gone"
                      for n, r in m["processes"].items())
    return (f"minute {m['minute']}/{total:g}: {m['lines']}/{m['frames']} frames answered "
            f"({m['lines_per_s']:.1f}/s), latency p50 {m['latency_ms_p50']:.0f} p90 {m['latency_ms_p90']:.0f} "
            f"p99 {m['latency_ms_p99']:.0f} ms, {m['driven_m']:.1f} m driven, stops "
            f"{', '.join(m['stops']) or 0}, load average {fmt(m['load_avg'], '.1f')}; {procs}")
