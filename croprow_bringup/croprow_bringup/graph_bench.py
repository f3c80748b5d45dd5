"""``croprow bench graph``: camera stamp → cmd_vel latency and rates over real DDS."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from croprow_bringup.session import GraphSession, LogSink, node, private_domain
from croprow_msgs_py import names, qos
from croprow_msgs_py.errors import GraphError
from croprow_msgs_py.image_conv import numpy_to_image, rgb_to_compressed
from croprow_msgs_py.line import STALE_AFTER_S
from croprow_perception.evaluation.cpu import CpuMeter, describe
from croprow_perception.evaluation.synthetic import field_image

from .camera_standin import JPEG_QUALITY, stock_environment

# inside: this process, croprow's profile; outside: the stand-in driver, its own process, stock DDS
# settings; outside-profile: the same driver after `eval "$(croprow dds env)"`
PUBLISHERS = {"inside": "a participant with croprow's DDS profile",
              "outside": "an outside process on stock DDS settings",
              "outside-profile": "an outside process with croprow's DDS profile (croprow dds env)"}
# --matrix: who publishes × JPEG or not × camera size
MATRIX = [(p, c, size) for p in PUBLISHERS for c in (False, True) for size in ((640, 360), (1280, 720))]


def _camera_message(width: int, height: int, compressed: bool):
    """One prebuilt camera frame (encoding is the camera's work, not measured here)."""
    frame = field_image(width, height)
    if compressed:
        return rgb_to_compressed(frame, "jpeg", JPEG_QUALITY, None, names.CAMERA_OPTICAL_FRAME)
    return numpy_to_image(frame, "rgb8", None, names.CAMERA_OPTICAL_FRAME)


def _stream(probe, pub, template, seconds: float, rate: float) -> int:
    """Publish ``template`` re-stamped with the current time at ``rate`` Hz for ``seconds``."""
    sent = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        template.header.stamp = probe.node.get_clock().now().to_msg()
        pub.publish(template)
        sent += 1
        time.sleep(max(0.0, t0 + sent / rate - time.perf_counter()))
    return sent


def _stream_outside(env: dict, width: int, height: int, compressed: bool, seconds: float,
                    rate: float, stock: bool = True) -> tuple[int, float, float, float]:
    """Run the stand-in camera driver as its own process on stock DDS settings (or croprow's with
    ``stock=False``); (frames sent, seconds, mean message bytes, the driver's CPU seconds streaming)."""
    cmd = [sys.executable, "-m", "croprow_bringup.camera_standin", "--width", str(width), "--height", str(height),
           "--rate", str(rate), "--duration", str(seconds), "--encoding", "jpeg" if compressed else "rgb8",
           "--settle", "0.5", "--wait", "30"]
    proc = subprocess.run(cmd, env=stock_environment(env) if stock else env, capture_output=True, text=True,
                          timeout=seconds + 120)
    lines = proc.stdout.strip().splitlines()
    if proc.returncode != 0 or not lines:
        raise GraphError(f"the stand-in camera driver failed (exit {proc.returncode}): {proc.stderr.strip()[-800:]}")
    sent = json.loads(lines[-1])
    return sent["frames_sent"], sent["seconds"], sent["mean_bytes"], sent["cpu_seconds"]


def _stream_metered(stream, pids: dict[str, int], line_log: list, seconds: float) -> tuple[tuple, dict]:
    """Run ``stream()`` (the outside driver, a blocking call) beside a CPU meter over the stream alone:
    from the first line perception answers until ``seconds`` − 0.5 s later (the driver's start-up,
    ≈ 2 s of imports and waiting for subscribers, would otherwise count as idle time)."""
    with ThreadPoolExecutor(1) as pool:
        future = pool.submit(stream)
        while not line_log and not future.done():
            time.sleep(0.01)
        meter = CpuMeter(pids)
        start = time.monotonic()
        while time.monotonic() - start < seconds - 0.5 and not future.done():
            time.sleep(0.05)
        cpu = meter.read()
        return future.result(), cpu


def _stat(fn, values: np.ndarray, *args) -> float:
    """``fn(values)`` as a float; NaN when there are no values (no two lines: no gap to measure)."""
    return float(fn(values, *args)) if values.size else float("nan")


def latency_figures(line_log: list, cmd_log: list, sent: int, seconds: float) -> dict:
    """Figures from (receive time, message) logs: each cmd_vel answers the newest line before it."""
    line_rx = np.array([t for t, _ in line_log])
    line_st = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, m in line_log])
    lat = []
    for t, _ in cmd_log:
        i = np.searchsorted(line_rx, t) - 1
        if i >= 0 and t - line_rx[i] < 0.2:
            lat.append((t - line_st[i]) * 1000)
    lat_a = np.array(lat)
    third = max(1, len(lat) // 3)
    gaps = np.diff(line_rx) * 1000
    out = {
        "input_hz": sent / seconds, "frames_sent": sent, "lines": len(line_log), "output_hz": len(cmd_log) / seconds,
        "latency_ms_median": _stat(np.median, lat_a), "latency_ms_p90": _stat(np.percentile, lat_a, 90),
        "latency_ms_first_third": _stat(np.median, lat_a[:third]),
        "latency_ms_last_third": _stat(np.median, lat_a[-third:]),
        "frames_processed_share": len(line_log) / sent if sent else 0.0,
        "line_gap_ms_max": _stat(np.max, gaps),
        "line_gaps_over_stale_limit": int(np.sum(gaps > 1000 * STALE_AFTER_S)),
    }
    out["backlog"] = bool(out["latency_ms_last_third"] > 2 * out["latency_ms_first_third"] + 20)
    return out


def _table(r: dict, width: int, height: int, compressed: bool) -> str:
    who = PUBLISHERS[r["publisher"]]
    return (
        f"input {r['input_hz']:.1f} Hz ({r['frames_sent']} frames {width}x{height} {'JPEG' if compressed else 'rgb8'}, "
        f"{r['mean_bytes'] / 1024:.0f} KB each, from {who}) "
        f"→ {r['lines']} lines, cmd_vel {r['output_hz']:.1f} Hz\n"
        f"latency camera stamp → cmd_vel: median {r['latency_ms_median']:.1f} ms, "
        f"p90 {r['latency_ms_p90']:.1f} ms (first third {r['latency_ms_first_third']:.1f}, "
        f"last third {r['latency_ms_last_third']:.1f}; backlog: {'yes' if r['backlog'] else 'no'})\n"
        f"longest gap between lines {r['line_gap_ms_max']:.0f} ms "
        f"({r['line_gaps_over_stale_limit']} gaps over the controller's {STALE_AFTER_S} s stale limit)\n"
        f"{describe(r['cpu'])}")


def bench_graph(seconds: float = 10.0, rate: float = 30.0, width: int = 640, height: int = 360,
                domain_id: int | None = None, perception_args: list[str] | None = None, compressed: bool = False,
                log: LogSink | None = None, publisher: str = "inside", dds: str = "loopback") -> dict:
    """Run perception + controller, feed ``rate`` Hz frames (rgb8, or JPEG with ``compressed``) for
    ``seconds``, measure latency. ``publisher`` 'inside': this process publishes with croprow's DDS
    profile; 'outside': a stand-in camera driver in its own process on stock settings (as on a robot).
    ``dds`` is the croprow nodes' profile (as ``croprow launch --dds``). A private DDS domain unless
    ``domain_id`` is given."""
    from geometry_msgs.msg import TwistStamped
    from sensor_msgs.msg import CompressedImage, Image

    from croprow_msgs_py.line_msg import line_message_type

    if publisher not in PUBLISHERS:
        raise GraphError(f"publisher must be one of {', '.join(PUBLISHERS)}, not {publisher!r}")
    topic = names.transport_topic(names.CAMERA_IMAGE, compressed)
    input_args = ["-p", "compressed:=true"] if compressed else []
    session = GraphSession([node("perception", input_args + list(perception_args or [])),
                            node("controller", ["-p", "armed_on_start:=true"])], log,
                           domain_id if domain_id is not None else private_domain(), dds=dds)
    with session:
        probe = session.probe("croprow_bench_graph")
        line_log = probe.record(line_message_type(), names.LINE, qos.RESULT, clock="wall")
        cmd_log = probe.record(TwistStamped, names.CMD_VEL, qos.CMD_VEL, clock="wall")
        pub = probe.node.create_publisher(CompressedImage if compressed else Image, topic, qos.CAMERA_PUB)
        template = _camera_message(width, height, compressed)
        session.wait_until(lambda: _stream(probe, pub, template, 0.1, 10.0) > 0 and bool(line_log), 60,
                           "the perception node's first line")
        time.sleep(1.0)
        line_log.clear()
        cmd_log.clear()
        pids = {name: session.graph.procs[name].pid for name in ("perception", "controller")} | {"bench": os.getpid()}
        if publisher.startswith("outside"):
            (sent, seconds, size, driver_cpu), cpu = _stream_metered(
                lambda: _stream_outside(session.env, width, height, compressed, seconds, rate,
                                        stock=publisher == "outside"), pids, line_log, seconds)
            cpu["driver_cores"] = driver_cpu / seconds
        else:
            meter = CpuMeter(pids)
            sent, size = _stream(probe, pub, template, seconds, rate), len(template.data)
            cpu = meter.read()
        time.sleep(0.5)
        result = latency_figures(list(line_log), list(cmd_log), sent, seconds)
    result.update(publisher=publisher, dds=dds, encoding="jpeg" if compressed else "rgb8", width=width, height=height,
                  mean_bytes=float(size), cpu=cpu)
    result["table"] = _table(result, width, height, compressed)
    return result


def _share(value: float | None, fmt: str) -> str:
    return "n/a" if value is None else format(value, fmt)


def matrix_table(rows: list[dict]) -> str:
    """One markdown table of bench_graph results (``--matrix``)."""
    out = ["| publisher | image | KB | answered | line gap max | camera → cmd_vel median / p90 | perception cores "
           "| steal |", "|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        who = {"inside": "inside, croprow profile", "outside": "outside, stock DDS",
               "outside-profile": "outside, croprow dds env"}[r["publisher"]]
        out.append(f"| {who} | {r['width']}x{r['height']} {r['encoding']} | {r['mean_bytes'] / 1024:.0f} | "
                   f"{100 * r['frames_processed_share']:.0f} % ({r['lines']}/{r['frames_sent']}) | "
                   f"{r['line_gap_ms_max']:.0f} ms | {r['latency_ms_median']:.0f} / {r['latency_ms_p90']:.0f} ms | "
                   f"{_share(r['cpu']['perception_cores'], '.2f')} | {_share(r['cpu']['steal'], '.0%')} |")
    return "\n".join(out)


def _raw_stamp(data: bytes) -> float:
    """header.stamp of a serialized sensor_msgs message (CDR: 4-byte encapsulation, then sec, nanosec)."""
    return int.from_bytes(data[4:8], "little", signed=True) + int.from_bytes(data[8:12], "little") * 1e-9


def bench_transport(seconds: float = 10.0, rate: float = 30.0, width: int = 1280, height: int = 720,
                    compressed: bool = False, publisher: str = "outside", dds: str = "loopback",
                    deserialize: bool = False, domain_id: int | None = None) -> dict:
    """Frames that reach a subscriber with no work behind it: what the transport alone loses.
    ``deserialize``: take them as messages (rclpy's conversion) instead of serialized bytes."""
    from sensor_msgs.msg import CompressedImage, Image

    if publisher not in PUBLISHERS:
        raise GraphError(f"publisher must be one of {', '.join(PUBLISHERS)}, not {publisher!r}")
    topic = names.transport_topic(names.CAMERA_IMAGE, compressed)
    msg_type = CompressedImage if compressed else Image
    session = GraphSession([], None, domain_id if domain_id is not None else private_domain(), dds=dds)
    with session:
        probe = session.probe("croprow_bench_transport")
        log = probe.record(msg_type, topic, qos.CAMERA_SUB, clock="wall", raw=not deserialize)
        if publisher.startswith("outside"):
            sent, seconds, size, _ = _stream_outside(session.env, width, height, compressed, seconds, rate,
                                                     stock=publisher == "outside")
        else:
            pub = probe.node.create_publisher(msg_type, topic, qos.CAMERA_PUB)
            template = _camera_message(width, height, compressed)
            session.wait_until(lambda: pub.get_subscription_count() > 0, 30, "the subscription to match")
            time.sleep(0.5)
            sent, size = _stream(probe, pub, template, seconds, rate), len(template.data)
        time.sleep(0.5)
        got = list(log)
    rx = np.array([t for t, _ in got])
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 if deserialize else _raw_stamp(m)
                       for _, m in got])
    gaps = np.diff(rx) * 1000
    r = {"publisher": publisher, "dds": dds, "encoding": "jpeg" if compressed else "rgb8", "width": width,
         "height": height, "mean_bytes": float(size), "frames_sent": sent, "received": len(got),
         "received_share": len(got) / sent if sent else 0.0, "deserialized": deserialize,
         "gap_ms_max": _stat(np.max, gaps), "latency_ms_median": _stat(np.median, (rx - stamps) * 1000)}
    who = PUBLISHERS[publisher]
    r["table"] = (f"{r['received']} of {sent} frames ({100 * r['received_share']:.0f} %) of {width}x{height} "
                  f"{r['encoding']} ({size / 1024:.0f} KB) from {who} reached a "
                  f"{'deserializing' if deserialize else 'raw'} subscriber ({dds}); "
                  f"longest gap {r['gap_ms_max']:.0f} ms, stamp → receive median {r['latency_ms_median']:.1f} ms")
    return r
