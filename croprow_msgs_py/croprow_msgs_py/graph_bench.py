"""``croprow bench graph``: camera stamp → cmd_vel latency and rates over real DDS."""
from __future__ import annotations

import sys
import time

import numpy as np
from geometry_msgs.msg import PolygonStamped, TwistStamped
from sensor_msgs.msg import CompressedImage, Image

from . import names, qos
from .dds import graph_environment
from .image_conv import numpy_to_image, rgb_to_compressed
from .launcher import Graph, NodeSpec
from .probe import Probe


def bench_graph(seconds: float = 10.0, rate: float = 30.0, width: int = 640, height: int = 360,
                domain_id: int | None = None, perception_args: list[str] | None = None, compressed: bool = False,
                log=sys.stderr) -> dict:
    """Run perception + controller, feed ``rate`` Hz frames (rgb8, or JPEG with ``compressed``) for
    ``seconds``, measure latency."""
    import os

    from croprow_perception.synthetic import field_image

    domain = domain_id if domain_id is not None else 150 + os.getpid() % 50
    env = graph_environment("loopback", domain)
    os.environ.update({k: env[k] for k in ("FASTRTPS_DEFAULT_PROFILES_FILE", "ROS_DOMAIN_ID",
                                           "ROS_AUTOMATIC_DISCOVERY_RANGE")})
    topic = names.CAMERA_COMPRESSED if compressed else names.CAMERA_IMAGE
    input_args = ["-p", "compressed:=true", "-p", f"image_topic:={topic}"] if compressed else []
    graph = Graph([NodeSpec("perception", "croprow_perception.node", ros_args=input_args + list(perception_args or [])),
                   NodeSpec("controller", "croprow_control.node", ros_args=["-p", "armed_on_start:=true"])],
                  env, out=log)
    probe = Probe("croprow_bench_graph")
    node = probe.node
    line_log = probe.record(PolygonStamped, names.LINE, qos.RESULT, clock="wall")
    cmd_log = probe.record(TwistStamped, names.CMD_VEL, qos.CMD_VEL, clock="wall")
    pub = node.create_publisher(CompressedImage if compressed else Image, topic, qos.CAMERA_PUB)
    try:
        graph.start()
        frame = field_image(width, height)

        stamp0 = node.get_clock().now().to_msg()
        template = (rgb_to_compressed(frame, "jpeg", 90, stamp0, names.CAMERA_OPTICAL_FRAME) if compressed
                    else numpy_to_image(frame, "rgb8", stamp0, names.CAMERA_OPTICAL_FRAME))

        def camera_msg():
            """The same frame, stamped now (encoding is the camera's work, not measured here)."""
            template.header.stamp = node.get_clock().now().to_msg()
            return template

        t_ready = time.monotonic() + 60
        while pub.get_subscription_count() == 0 or not line_log:
            if time.monotonic() > t_ready or graph.poll():
                raise SystemExit("bench graph: the nodes did not come up")
            pub.publish(camera_msg())
            time.sleep(0.1)
        time.sleep(1.0)
        line_log.clear()
        cmd_log.clear()
        sent = 0
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            pub.publish(camera_msg())
            sent += 1
            next_t = t0 + sent / rate
            time.sleep(max(0.0, next_t - time.perf_counter()))
        time.sleep(0.5)
    finally:
        graph.stop()
        probe.close()
    lines = [(t, m.header.stamp.sec + m.header.stamp.nanosec * 1e-9) for t, m in line_log]
    cmds = [t for t, _ in cmd_log]
    # each cmd_vel answers the newest line received before it
    line_rx = np.array([t for t, _ in lines])
    line_st = np.array([s for _, s in lines])
    lat = []
    for t in cmds:
        i = np.searchsorted(line_rx, t) - 1
        if i >= 0 and t - line_rx[i] < 0.2:
            lat.append((t - line_st[i]) * 1000)
    lat_a = np.array(lat) if lat else np.array([np.nan])
    third = max(1, len(lat) // 3)
    gaps = np.diff(line_rx) * 1000 if len(line_rx) > 1 else np.array([np.nan])
    result = {
        "input_hz": sent / seconds, "frames_sent": sent, "lines": len(lines), "output_hz": len(cmds) / seconds,
        "latency_ms_median": float(np.nanmedian(lat_a)), "latency_ms_p90": float(np.nanpercentile(lat_a, 90)),
        "latency_ms_first_third": float(np.median(lat_a[:third])), "latency_ms_last_third": float(np.median(lat_a[-third:])),
        "frames_processed_share": len(lines) / sent if sent else 0.0,
        "line_gap_ms_max": float(np.nanmax(gaps)),
        "line_gaps_over_stale_limit": int(np.sum(gaps > 500.0)),
    }
    result["backlog"] = bool(result["latency_ms_last_third"] > 2 * result["latency_ms_first_third"] + 20)
    result["table"] = (
        f"input {result['input_hz']:.1f} Hz ({sent} frames {width}x{height} {'JPEG' if compressed else 'rgb8'}) "
        f"→ {len(lines)} lines, "
        f"cmd_vel {result['output_hz']:.1f} Hz\n"
        f"latency camera stamp → cmd_vel: median {result['latency_ms_median']:.1f} ms, "
        f"p90 {result['latency_ms_p90']:.1f} ms (first third {result['latency_ms_first_third']:.1f}, "
        f"last third {result['latency_ms_last_third']:.1f}; backlog: {'yes' if result['backlog'] else 'no'})\n"
        f"longest gap between lines {result['line_gap_ms_max']:.0f} ms "
        f"({result['line_gaps_over_stale_limit']} gaps over the controller's 0.5 s stale limit)")
    return result
