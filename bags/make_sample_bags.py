"""Regenerate the sample bags of this folder (see README.md).

    python bags/make_sample_bags.py field   # needs ../shared/data/crdld_v1 (CRDLD test images)
    python bags/make_sample_bags.py sim     # runs the simulated graph for a few seconds and records it
"""
from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def field_bag(out: Path = HERE / "crdld_field", n: int = 48, rate: float = 15.0) -> None:
    """CRDLD test frames, un-squeezed to 640x360, as JPEG CompressedImage + CameraInfo at ``rate`` Hz."""
    import cv2
    from builtin_interfaces.msg import Time
    from rclpy.serialization import serialize_message

    from croprow_msgs_py import names
    from croprow_msgs_py.bags import BagWriter
    from croprow_msgs_py.image_conv import rgb_to_compressed
    from croprow_sim.camera import CameraParams
    from croprow_sim.node import camera_info

    src = ROOT.parent / "shared" / "data" / "crdld_v1" / "test" / "image"
    if not src.is_dir():
        raise SystemExit(f"{src} not found: the field bag is made from CRDLD test images")
    if out.exists():
        shutil.rmtree(out)
    writer = BagWriter(out, "mcap")
    cam = CameraParams()
    t0 = 1_690_000_000 * 10**9  # a plausible July 2023 recording time
    for i in range(n):
        bgr = cv2.imread(str(src / f"{i * 5}.jpg"))  # every 5th frame: a spread of field conditions
        rgb = cv2.cvtColor(cv2.resize(bgr, (640, 360), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)
        t = t0 + int(i * 1e9 / rate)
        stamp = Time(sec=t // 10**9, nanosec=t % 10**9)
        msg = rgb_to_compressed(rgb, "jpeg", 85, stamp, names.CAMERA_OPTICAL_FRAME)
        writer.write(names.CAMERA_COMPRESSED, "sensor_msgs/msg/CompressedImage", t, serialize_message(msg))
        writer.write(names.CAMERA_INFO, "sensor_msgs/msg/CameraInfo", t, serialize_message(camera_info(cam, stamp)))
    writer.close()
    print(f"wrote {out}")


def sim_bag(out: Path = HERE / "sim_run", seconds: float = 10.0) -> None:
    """The simulated graph (sim + perception + controller) recorded for ``seconds`` of wall time."""
    import os

    from croprow_msgs_py import names
    from croprow_msgs_py.bags import record
    from croprow_msgs_py.dds import graph_environment
    from croprow_msgs_py.launcher import Graph, NodeSpec

    env = graph_environment("loopback", 97)
    os.environ.update(env)
    if out.exists():
        shutil.rmtree(out)
    sim_time = ["-p", "use_sim_time:=true"]
    graph = Graph([
        NodeSpec("sim", "croprow_sim.node", ros_args=["-p", "publish_compressed:=true", "-p", "start_heading_deg:=8.0",
                                                       "-p", "scenario_set:=field.row_count=11"]),
        NodeSpec("perception", "croprow_perception.node", ros_args=sim_time),
        NodeSpec("controller", "croprow_control.node", ros_args=sim_time + ["-p", "armed_on_start:=true",
                                                                               "-p", "rearm_after_s:=0.0"]),
    ], env)
    graph.start()
    try:
        time.sleep(8.0)  # nodes start; the sim waits in lockstep for the first answers
        topics = [names.CAMERA_COMPRESSED, names.CAMERA_INFO, names.ODOM, names.CMD_VEL, names.SIM_TRUTH,
                  names.LINE, names.CLOCK]
        record(out, topics, "mcap", duration=seconds)
    finally:
        graph.stop()
    print(f"wrote {out}")


if __name__ == "__main__":
    what = sys.argv[1:] or ["field", "sim"]
    for w in what:
        {"field": field_bag, "sim": sim_bag}[w]()
