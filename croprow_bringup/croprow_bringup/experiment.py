"""``croprow experiment servoing``: the paper's visual-servoing trials with the full node graph.

The simulator node runs in this process (a real rclpy node on DDS); perception and controller run
as their own processes on simulated time, exactly as ``croprow launch sim`` starts them.
"""
from __future__ import annotations

import json
import math
import sys
import threading
import time
from pathlib import Path

import numpy as np

from croprow_msgs_py.errors import GraphError
from croprow_sim.servo_metrics import TrialTrace, summarise_trials, trial_headings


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


class SimHarness:
    """Perception and controller as processes on simulated time (``croprow launch sim``'s graph), and the
    sim node in this process (a real rclpy node on DDS) so trials can be reset between runs."""

    def __init__(self, out: Path, scenario: str | None, overrides: list[str] | None,
                 controller_args: list[str] | None, perception_args: list[str] | None, video: bool,
                 sim_settings: dict | None = None) -> None:
        from croprow_bringup.session import GraphSession, LogSink, node

        sim_time = ["-p", "use_sim_time:=true"]
        overlay = ["-p", "publish_overlay:=true"] if video else []
        self.session = GraphSession(
            [node("perception", sim_time + overlay + list(perception_args or [])),
             # rearm_after_s 0: the trials stop and reset the robot, it must resume without a new arm
             node("controller", sim_time + ["-p", "armed_on_start:=true", "-p", "rearm_after_s:=0.0"]
                  + list(controller_args or []))],
            LogSink(out / "graph.log"))
        self.settings = {"scenario": str(scenario or ""), "scenario_set": ";".join(overrides or []),
                         **(sim_settings or {})}
        self.video = video
        self.recording = threading.Event()
        self.video_frames: list[np.ndarray] = []

    def __enter__(self) -> "SimHarness":
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from croprow_msgs_py import names
        from croprow_sim.node import SimNode

        self.session.start()
        self.ctx = Context()
        rclpy.init(context=self.ctx)
        self.sim = SimNode(self.settings, autostart=False, context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)  # callbacks are short; see node_main.run_node
        self.executor.add_node(self.sim)
        if self.video:
            self._record_overlays()
        threading.Thread(target=self.executor.spin, daemon=True).start()
        self.session.wait_until(lambda: self.sim.image_pub.get_subscription_count() > 0
                                and self.sim.count_subscribers(names.LINE) >= 2, 90,
                                "the perception and controller nodes")
        return self

    def _record_overlays(self) -> None:
        from sensor_msgs.msg import Image

        from croprow_msgs_py import names, qos
        from croprow_msgs_py.image_conv import image_to_rgb

        def keep(msg) -> None:
            if self.recording.is_set():
                self.video_frames.append(image_to_rgb(msg))

        self.sim.create_subscription(Image, names.OVERLAY, keep, qos.CAMERA_SUB)

    def __exit__(self, *exc) -> None:
        import rclpy

        self.sim.pause(wait=False)
        self.session.stop()
        self.executor.shutdown()
        self.sim.close()
        self.sim.destroy_node()
        rclpy.shutdown(context=self.ctx)

    def run_trial(self, k: int, heading: float, record: bool, log) -> TrialTrace:
        """Reset the robot to ``heading`` (deg) on the row and drive until the row ends."""
        sim = self.sim
        sim.pause()
        sim.sim.command(0.0, 0.0)
        sim.advance(1.0)  # stale lines make the controller stop and reset between trials
        sim.sim.reset(0.0, 0.0, heading)
        rec_h, rec_l, rec_f = [], [], []

        def on_frame(truth, found) -> None:
            rec_h.append(math.degrees(truth.heading_error))
            rec_l.append(truth.lateral)
            rec_f.append(found)

        sim.on_frame = on_frame
        if record:
            self.recording.set()
        sim.start()
        t0 = time.monotonic()
        max_frames = frame_limit(sim.scenario)
        while sim.running:
            if len(rec_h) >= max_frames:
                print(f"trial {k + 1}: stopped after {max_frames} frames without reaching the row end", file=log)
                sim.pause()
                break
            self.session.check()
            if time.monotonic() - t0 > 600:
                raise GraphError(f"trial {k + 1} took over 10 minutes")
            time.sleep(0.05)
        time.sleep(0.2)
        self.recording.clear()
        return TrialTrace(heading, np.array(rec_h), np.array(rec_l), np.array(rec_f, bool))


def write_results(out: Path, scenario, traces: list[TrialTrace], per_trial: list[dict]) -> dict:
    """summary.json, trials.json, traces.npz and servoing.png; returns the summary."""
    summary = summarise_trials(per_trial)
    summary.update(scenario=scenario.name, camera_rate_hz=scenario.camera.rate, settle_band_deg=2.0,
                   departure_threshold_m=0.3)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    (out / "trials.json").write_text(json.dumps(per_trial, indent=1))
    np.savez_compressed(out / "traces.npz", **{f"trial{k}_heading_deg": t.heading_deg for k, t in enumerate(traces)},
                        **{f"trial{k}_lateral_m": t.lateral_m for k, t in enumerate(traces)})
    _plots(out, traces, scenario.camera.rate)
    return summary


def run_servoing(trials: int = 20, scenario: str | None = None, out: Path = Path("servoing_out"),
                 max_heading: float = 20.0, controller_args: list[str] | None = None,
                 perception_args: list[str] | None = None, progress: bool = True,
                 video_trial: int | None = None, overrides: list[str] | None = None, log=sys.stderr) -> dict:
    """Run the trials; writes summary.json, trials.json, servoing.png (and a GIF for ``video_trial``)."""
    from tqdm import tqdm

    out.mkdir(parents=True, exist_ok=True)
    traces: list[TrialTrace] = []
    per_trial: list[dict] = []
    with SimHarness(out, scenario, overrides, controller_args, perception_args, video_trial is not None) as h:
        bar = tqdm(trial_headings(trials, max_heading), desc="servoing trials", unit="trial", disable=not progress,
                   file=log)
        for k, heading in enumerate(bar):
            tr = h.run_trial(k, heading, video_trial == k, log)
            m = tr.metrics()
            traces.append(tr)
            per_trial.append(m)
            bar.set_postfix(dtheta=f"{m['mean_abs_dtheta_deg']:.2f}", lat_cm=f"{m['mean_abs_lateral_cm']:.2f}",
                            settle=m["settling_frames"])
    summary = write_results(out, h.sim.scenario, traces, per_trial)
    if h.video_frames:
        write_gif(out / "camera.gif", h.video_frames)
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
