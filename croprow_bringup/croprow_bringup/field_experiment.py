"""``croprow experiment field``: drive whole fields (row ends, headland turns, next rows) with the full
node graph — the sim node in this process, perception and controller as their own processes on
simulated time, as ``croprow launch sim`` starts them. Each trial is a new field (seed, and the grid
of ``--vary`` values); the controller is re-armed for each, which starts its mission afresh.
"""
from __future__ import annotations

import itertools
import json
import math
import sys
import time
from pathlib import Path

from croprow_msgs_py.errors import ConfigError, GraphError
from croprow_sim.field_metrics import Frame, summarise, trial_metrics
from croprow_sim.scenario import load_scenario

TERMINAL_WAIT = 1.5  # s of sim time the robot must stand still in a stopped state before a trial ends


def trial_overrides(base: list[str], vary: list[str], trials: int, seed: int) -> list[list[str]]:
    """Scenario overrides of each trial: ``base``, the next combination of ``vary`` ('field.key=a,b,c'
    each), and field.seed = seed + trial."""
    axes = []
    for item in vary:
        key, sep, values = item.partition("=")
        if not sep or "." not in key or not values:
            raise ConfigError(f"--vary {item!r} must look like section.key=v1,v2,…")
        axes.append([f"{key}={v.strip()}" for v in values.split(",") if v.strip()])
    grid = list(itertools.product(*axes)) or [()]
    return [list(base) + list(grid[k % len(grid)]) + [f"field.seed={seed + k}"] for k in range(trials)]


def first_seed(scenario: str | None, overrides: list[str] | None, seed: int | None) -> int:
    """The first trial's field.seed: ``seed`` when given, else what the scenario file (and its overrides) says,
    so that a flag left at its default never replaces a value the file sets."""
    return seed if seed is not None else load_scenario(scenario, list(overrides or [])).field.seed


class _MissionWatch:
    """The controller's mission record (its latched topic), read by the sim node's executor."""

    def __init__(self, node) -> None:
        from croprow_msgs_py import names, qos
        from croprow_msgs_py.mission_msg import mission_message_type

        self.state: dict = {}
        node.create_subscription(mission_message_type(), names.MISSION, self._on, qos.LATCHED)

    def _on(self, msg) -> None:
        from croprow_msgs_py.mission_msg import MissionMessageError, decode_mission

        try:
            self.state = decode_mission(msg)
        except MissionMessageError:
            pass


def _set_armed(node, armed: bool, timeout: float = 10.0) -> None:
    from std_srvs.srv import SetBool

    from croprow_msgs_py import names

    client = node.create_client(SetBool, f"/{names.CONTROLLER_NODE}/enable")
    try:
        if not client.wait_for_service(timeout_sec=timeout):
            raise GraphError("the controller's ~/enable service did not appear")
        future = client.call_async(SetBool.Request(data=armed))
        end = time.monotonic() + timeout
        while not future.done() and time.monotonic() < end:
            time.sleep(0.02)
        if not future.done():
            raise GraphError("the controller did not answer ~/enable")
    finally:
        node.destroy_client(client)


def run_trial(h, scenario, start_x: float, max_frames: int, log) -> list[Frame]:
    """One field: robot at ``start_x`` on the central row; until the mission stops it for good."""
    sim = h.sim
    sim.pause()
    sim.sim.command(0.0, 0.0)
    _set_armed(sim, False)
    sim.replace(scenario, start_x)
    frames: list[Frame] = []

    def on_frame(truth, found) -> None:
        s = sim.sim.robot.state
        m = h.watch.state
        frames.append(Frame(sim.sim.time, s.x, s.y, s.yaw, str(m.get("state", "")).lower(),
                            int(m.get("rows_done", 0) or 0)))

    sim.on_frame = on_frame
    if h.video and h.record_this:
        h.recording.set()
    _set_armed(sim, True)
    sim.start()
    t0 = time.monotonic()
    still_since = None
    while True:
        time.sleep(0.05)
        h.session.check()
        m = h.watch.state
        stopped = bool(m.get("stop_reason")) and m.get("armed") and abs(sim.sim.robot.state.v) < 1e-3
        if stopped and frames:
            still_since = still_since if still_since is not None else frames[-1].t
            if frames[-1].t - still_since >= TERMINAL_WAIT:
                break
        else:
            still_since = None
        if len(frames) >= max_frames:
            print(f"trial stopped after {max_frames} frames (mission: {m.get('state')}, {m.get('reason')})",
                  file=log)
            break
        if time.monotonic() - t0 > 1800:
            raise GraphError("a field trial took over 30 minutes")
    sim.pause()
    h.recording.clear()
    return frames


def _plot_paths(out: Path, fields, traces: list[list[Frame]], per_trial: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(traces)
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.6 * rows), squeeze=False)
    for k, (fld, tr, m) in enumerate(zip(fields, traces, per_trial)):
        ax = axes[k // cols][k % cols]
        crops = [(p.x, p.y) for p in fld.plants if not p.weed]
        weeds = [(p.x, p.y) for p in fld.plants if p.weed]
        if weeds:
            ax.scatter(*zip(*weeds), s=1, c="olive", alpha=0.4)
        ax.scatter(*zip(*crops), s=2, c="green")
        ax.plot([f.x for f in tr], [f.y for f in tr], c="tab:red", lw=1.2)
        ax.plot(tr[0].x, tr[0].y, "o", c="tab:red", ms=4)
        ys = [f.y for f in tr]
        ax.set_ylim(min(ys) - 1.0, max(ys) + 1.0)
        ax.set_xlim(min(min(f.x for f in tr), 0) - 0.5, max(max(f.x for f in tr), fld.params.row_length) + 0.5)
        ax.set_aspect("equal")
        errs = ", ".join(f"{e:+.2f}" for e in m["row_end_stop_errors_m"])
        ax.set_title(f"trial {k + 1}: spacing {fld.params.row_spacing:.2f} m, κ {fld.params.curvature:g}/m\n"
                     f"stops past the last plant: {errs} m", fontsize=8)
        ax.tick_params(labelsize=7)
    for k in range(n, rows * cols):
        axes[k // cols][k % cols].axis("off")
    fig.suptitle("croprow experiment field — robot paths (red) over the fields (crop green, weeds olive)")
    fig.tight_layout()
    fig.savefig(out / "paths.png", dpi=110)
    plt.close(fig)


def run_field(rows: int, trials: int, out: Path, scenario: str | None = None, overrides: list[str] | None = None,
              vary: list[str] | None = None, at_row_end: str = "serpentine", start_x: float | None = None,
              seed: int | None = None, gif_trial: int | None = 0, ros_args: list[str] | None = None,
              progress: bool = True, log=sys.stderr) -> dict:
    """Run the trials; writes summary.json, trials.json, paths.png and field.gif (of ``gif_trial``). Trial k's
    field.seed is ``seed`` + k; ``seed`` None: the scenario's own field.seed (with ``overrides``) + k."""
    from tqdm import tqdm

    from croprow_sim.field import generate_field

    from .experiment import SimHarness, write_gif

    out.mkdir(parents=True, exist_ok=True)
    per_trial_sets = trial_overrides(overrides or [], vary or [], trials, first_seed(scenario, overrides, seed))
    scenarios = [load_scenario(scenario, sets) for sets in per_trial_sets]  # validated before anything starts
    for sc in scenarios:
        if sc.field.row_extension > 0:
            raise ConfigError("experiment field needs rows that end: set field.row_extension=0 (the field scenario "
                              "does)")
    mission = ["-p", f"mission.at_row_end:={at_row_end}", "-p", f"mission.rows:={rows}",
               "-p", f"mission.headland_width_m:={scenarios[0].field.headland_width}"]
    controller = mission + list(ros_args or [])
    traces, per_trial, fields = [], [], []
    harness = SimHarness(out, scenario, per_trial_sets[0], controller, list(ros_args or []), gif_trial is not None)
    harness.settings["stop_at_row_end"] = False
    with harness as h:
        h.watch = _MissionWatch(h.sim)
        bar = tqdm(list(enumerate(scenarios)), desc="field trials", unit="trial", disable=not progress, file=log)
        for k, sc in bar:
            x0 = start_x if start_x is not None else (0.3 if at_row_end != "stop" else sc.field.row_length - 3.5)
            h.record_this = gif_trial == k
            limit = int((rows * (sc.field.row_length / 0.3 + 25) + 20) * sc.camera.rate)
            frames = run_trial(h, sc, x0, limit, log)
            fld = generate_field(sc.field)
            m = trial_metrics(fld, frames)
            m.update(trial=k, overrides=per_trial_sets[k])
            traces.append(frames)
            per_trial.append(m)
            fields.append(fld)
            bar.set_postfix(rows=m["rows_completed"], stop=",".join(f"{e:+.2f}" for e in m["row_end_stop_errors_m"]))
    summary = summarise(per_trial, scenarios[0].field.headland_width)
    summary.update(at_row_end=at_row_end, rows_per_trial=rows, scenario=scenarios[0].name, vary=vary or [])
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    (out / "trials.json").write_text(json.dumps(per_trial, indent=1))
    _plot_paths(out, fields, traces, per_trial)
    if h.video_frames:
        # a 4-row serpentine is ≈ 2500 frames: every 6th made an 18 MB GIF; ≈ 150 frames stay near 2 MB
        write_gif(out / "field.gif", h.video_frames, every=max(6, len(h.video_frames) // 150))
    return summary
