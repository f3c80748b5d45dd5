"""``croprow experiment servoing``: the paper's visual-servoing trials with the full node graph.

The simulator node runs in this process (a real rclpy node on DDS); perception and controller run
as their own processes on simulated time, exactly as ``croprow launch sim`` starts them.
"""
from __future__ import annotations

import json
import math
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np

from .servo_metrics import TrialTrace, summarise_trials, trial_headings


def _plots(out: Path, traces: list[TrialTrace], fps: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    for tr in traces:
        c = "tab:red" if tr.initial_heading_deg > 0 else "tab:blue"
        axes[0].plot(tr.heading_deg, color=c, alpha=0.6, lw=1)
        axes[1].plot(tr.lateral_m * 100, color=c, alpha=0.6, lw=1)
    for ax in axes:
        ax.axhline(0, color="k", lw=0.5)
        ax.grid(alpha=0.3)
    axes[0].axhspan(-2, 2, color="g", alpha=0.1, label="±2° settling band")
    axes[0].set_ylabel("heading error Δθ (deg)")
    axes[0].legend(loc="upper right")
    axes[1].set_ylabel("lateral error (cm)")
    axes[1].set_xlabel(f"frame ({fps:g} Hz)")
    axes[0].set_title("visual servoing from ±(0–20)° initial heading (cf. paper Figs. 20–21)")
    fig.tight_layout()
    fig.savefig(out / "servoing.png", dpi=110)
    plt.close(fig)


def frame_limit(scenario, speed: float = 0.4) -> int:
    """Frames after which a trial is abandoned: twice the time the row needs at ``speed``."""
    return int(2 * scenario.field.row_length / speed * scenario.camera.rate)


def run_servoing(trials: int = 20, scenario: str | None = None, out: Path = Path("servoing_out"),
                 max_heading: float = 20.0, controller_args: list[str] | None = None,
                 perception_args: list[str] | None = None, progress: bool = True,
                 video_trial: int | None = None, overrides: list[str] | None = None, log=sys.stderr) -> dict:
    """Run the trials; writes summary.json, trials.json, servoing.png (and a GIF for ``video_trial``)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import Image
    from tqdm import tqdm

    from croprow_msgs_py import names, qos
    from croprow_msgs_py.dds import graph_environment
    from croprow_msgs_py.launcher import Graph, NodeSpec

    from .node import SimNode

    out.mkdir(parents=True, exist_ok=True)
    env = graph_environment("loopback", int(os.environ.get("ROS_DOMAIN_ID") or 120 + os.getpid() % 80))
    os.environ.update({k: env[k] for k in ("FASTRTPS_DEFAULT_PROFILES_FILE", "ROS_DOMAIN_ID",
                                           "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION")})
    sim_time = ["-p", "use_sim_time:=true"]
    log_file = open(out / "graph.log", "w")
    overlay = ["-p", "publish_overlay:=true"] if video_trial is not None else []
    graph = Graph([NodeSpec("perception", "croprow_perception.node",
                            ros_args=sim_time + overlay + list(perception_args or [])),
                   NodeSpec("controller", "croprow_control.node",
                            ros_args=sim_time + ["-p", "armed_on_start:=true"] + list(controller_args or []))],
                  env, out=log_file)
    ctx = Context()
    rclpy.init(context=ctx)
    sim_node = SimNode({"scenario": str(scenario or ""), "scenario_set": ";".join(overrides or [])},
                       autostart=False, context=ctx)
    executor = SingleThreadedExecutor(context=ctx)  # callbacks are short; see node_main.run_node
    executor.add_node(sim_node)
    spin = threading.Thread(target=executor.spin, daemon=True)
    recording = threading.Event()
    if video_trial is not None:
        from croprow_msgs_py.image_conv import image_to_rgb

        sim_node.create_subscription(Image, names.OVERLAY, lambda m: recording.is_set() and frames_for_video.append(
            image_to_rgb(m)), qos.CAMERA_SUB)
    traces: list[TrialTrace] = []
    per_trial: list[dict] = []
    frames_for_video: list[np.ndarray] = []
    try:
        graph.start()
        spin.start()
        deadline = time.monotonic() + 90
        while sim_node.image_pub.get_subscription_count() == 0 or sim_node.count_subscribers(names.LINE) < 2:
            if time.monotonic() > deadline or graph.poll():
                raise SystemExit(f"the perception/controller nodes did not come up; see {out / 'graph.log'}")
            time.sleep(0.1)
        headings = trial_headings(trials, max_heading)
        bar = tqdm(headings, desc="servoing trials", unit="trial", disable=not progress, file=log)
        for k, heading in enumerate(bar):
            sim_node.pause()
            sim_node.sim.command(0.0, 0.0)
            sim_node.advance(1.0)  # stale lines make the controller stop and reset between trials
            sim_node.sim.reset(0.0, 0.0, heading)
            rec_h, rec_l, rec_f = [], [], []

            def on_frame(truth, found, _h=rec_h, _l=rec_l, _f=rec_f):
                _h.append(math.degrees(truth.heading_error))
                _l.append(truth.lateral)
                _f.append(found)

            sim_node.on_frame = on_frame
            if video_trial == k:
                recording.set()
            sim_node.start()
            t0 = time.monotonic()
            max_frames = frame_limit(sim_node.scenario)
            while sim_node.running:
                if len(rec_h) >= max_frames:
                    print(f"trial {k + 1}: stopped after {max_frames} frames without reaching the row end", file=log)
                    sim_node.pause()
                    break
                if graph.poll():
                    raise SystemExit(f"a node died during trial {k + 1}; see {out / 'graph.log'}")
                if time.monotonic() - t0 > 600:
                    raise SystemExit(f"trial {k + 1} took over 10 minutes")
                time.sleep(0.05)
            time.sleep(0.2)
            recording.clear()
            tr = TrialTrace(heading, np.array(rec_h), np.array(rec_l), np.array(rec_f, bool))
            m = tr.metrics()
            traces.append(tr)
            per_trial.append(m)
            bar.set_postfix(dtheta=f"{m['mean_abs_dtheta_deg']:.2f}", lat_cm=f"{m['mean_abs_lateral_cm']:.2f}",
                            settle=m["settling_frames"])
    finally:
        sim_node.pause(wait=False)
        graph.stop()
        executor.shutdown()
        sim_node.close()
        sim_node.destroy_node()
        rclpy.shutdown(context=ctx)
        log_file.close()
    summary = summarise_trials(per_trial)
    summary.update(scenario=sim_node.scenario.name, camera_rate_hz=sim_node.scenario.camera.rate,
                   settle_band_deg=2.0, departure_threshold_m=0.3)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    (out / "trials.json").write_text(json.dumps(per_trial, indent=1))
    np.savez_compressed(out / "traces.npz", **{f"trial{k}_heading_deg": t.heading_deg for k, t in enumerate(traces)},
                        **{f"trial{k}_lateral_m": t.lateral_m for k, t in enumerate(traces)})
    _plots(out, traces, sim_node.scenario.camera.rate)
    if frames_for_video:
        write_gif(out / "camera.gif", frames_for_video)
    return summary


def write_gif(path: Path, frames: list[np.ndarray], every: int = 3, width: int = 320) -> None:
    """An animated GIF of (overlay) frames, subsampled to keep it small."""
    import cv2
    from PIL import Image as PILImage

    imgs = []
    for f in frames[::every]:
        h = int(f.shape[0] * width / f.shape[1])
        imgs.append(PILImage.fromarray(cv2.resize(f, (width, h), interpolation=cv2.INTER_AREA)))
    if imgs:
        imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=int(1000 * every / 30), loop=0)
