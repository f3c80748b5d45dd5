"""Verbs of the simulator: sim dataset, experiment servoing, bench sim, demo."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from croprow_msgs_py.config import add_flags, from_flags
from croprow_msgs_py.errors import ConfigError
from croprow_msgs_py.plugins import Verbs


def register(verbs: Verbs) -> None:
    s = verbs.group("sim", help="simulator tools")
    p = s.add_parser("dataset", help="render image/label pairs in the CRDLD layout")
    p.add_argument("--n", type=int, default=200, help="number of pairs")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--scenario", default=None, help="scenario YAML or name (default, hard)")
    p.add_argument("--vary", action="store_true", help="randomise field, light and soil per image (for training)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--size", type=int, default=512, help="square output side, as CRDLD (0 = camera size)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="scenario override")
    p.set_defaults(func=cmd_dataset)

    p = s.add_parser("check", help="validate a scenario file and print it")
    p.add_argument("scenario")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    p.set_defaults(func=cmd_check)

    e = verbs.group("experiment", help="closed-loop experiments")
    p = e.add_parser("servoing", help="the paper's visual-servoing trials in the sim, full node graph",
                     description="Everything after --ros-args goes to the perception and controller nodes "
                                 "(e.g. --ros-args -p tsm.near_strip_start:=0.0 -p ki:=0.5).")
    p.add_argument("--trials", type=int, default=20)
    p.add_argument("--scenario", default=None)
    p.add_argument("--out", type=Path, default=Path("servoing_out"))
    p.add_argument("--max-heading", type=float, default=20.0, help="largest initial heading (deg)")
    p.add_argument("--video-trial", type=int, default=None, help="write camera.gif of this trial (0-based)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="scenario override")
    p.set_defaults(func=cmd_servoing)

    p = e.add_parser("sweep", help="servoing trials over a grid of field conditions → table + plot",
                     description="Everything after --ros-args goes to the perception and controller nodes.")
    p.add_argument("--trials", type=int, default=4, help="trials per point")
    p.add_argument("--scenario", default=None, help="base scenario (default: default)")
    p.add_argument("--point", action="append", default=None, metavar="'LABEL: SECTION.KEY=VALUE; …'",
                   help="a grid point (repeat); default: curvature ±0.05, spacing 0.45/0.75 m, plants 2/15 cm, "
                        "weeds 20/m², gaps 20 %%")
    p.add_argument("--out", type=Path, default=Path("sweep_out"))
    p.set_defaults(func=cmd_sweep)

    p = e.add_parser("field", help="whole fields: row ends, headland turns, next rows (full node graph)",
                     description="Each trial is a new field (field.seed = the first trial's seed + trial, and the next "
                                 "combination of --vary). Everything after --ros-args goes to the perception "
                                 "and controller nodes (e.g. --ros-args -p mission.end_offset:=0.2).")
    p.add_argument("--rows", type=int, default=4, help="rows to drive per trial (serpentine)")
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--at-row-end", default="serpentine", choices=("stop", "serpentine", "turn_left", "turn_right"))
    p.add_argument("--scenario", default="field", help="scenario YAML or name (default: field)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="scenario override")
    p.add_argument("--vary", action="append", default=[], metavar="SECTION.KEY=V1,V2,…",
                   help="values the trials cycle through (repeat for a grid), e.g. field.row_spacing=0.5,0.75")
    p.add_argument("--start-x", type=float, default=None,
                   help="start position along the first row (m; default 0.3, or 3.5 m before the end for stop)")
    p.add_argument("--seed", type=int, default=None,
                   help="field seed of the first trial (default: the scenario's field.seed; the field scenario's is 1)")
    p.add_argument("--gif-trial", type=int, default=0, help="write field.gif of this trial (0-based; -1 = none)")
    p.add_argument("--out", type=Path, default=Path("field_out"))
    p.add_argument("--fast", action="store_true",
                   help="the same trials in one process per worker without DDS (croprow_sim/fastloop.py): "
                        "summary.json and trials.json, no plots; --ros-args are refused")
    p.add_argument("--workers", type=int, default=0, help="--fast: worker processes (0 = one per core)")
    p.set_defaults(func=cmd_field)

    p = e.add_parser("endurance", help="fields drawn from a distribution, driven serpentine in the fast loop until "
                                        "--km: interventions, km per intervention, cross-track error",
                     description="Each field is drawn from --fields (a YAML of ranges; shipped: default, hard in "
                                 "croprow_sim/scenarios/endurance) and driven in the in-process loop "
                                 "(croprow_sim/fastloop.py) by the nodes' default parameters; after each "
                                 "intervention the robot is put back on its row (croprow_sim/endurance.py).")
    p.add_argument("--km", type=float, required=True, help="distance to drive (the last field is driven whole)")
    p.add_argument("--fields", default="default", help="distribution YAML or a shipped name (default, hard)")
    p.add_argument("--seed", type=int, default=0, help="seed of the run: field k is drawn from (seed, k)")
    p.add_argument("--workers", type=int, default=0, help="worker processes (0 = one per core)")
    p.add_argument("--rate", type=float, default=10.0, help="camera frames per second (the graph's is 30)")
    p.add_argument("--size", default="320x180", help="rendered camera frame, WIDTHxHEIGHT")
    p.add_argument("--cluster", default=None, metavar="ADDRESS",
                   help="run the fields on a Ray cluster (ray.init(address=ADDRESS); 'local' starts one here)")
    p.add_argument("--max-fields", type=int, default=100000, help="stop after this many fields whatever --km says")
    p.add_argument("--out", type=Path, default=Path("endurance_out"))
    p.set_defaults(func=cmd_endurance)

    p = verbs.group("bench", help="benchmarks that print figures").add_parser(
        "sim", help="rendered frames/s at the scenario's resolution")
    p.add_argument("--scenario", default=None)
    p.add_argument("--frames", type=int, default=90)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_bench_sim)

    from .soak_metrics import SoakLimits

    p = verbs.group("bench", help="benchmarks that print figures").add_parser(
        "soak", help="the armed graph driving in the simulator for N minutes: per-minute rate, latency, the "
                     "nodes' RSS, threads and open fds, stops; fails on growth, a falling rate or a stop",
        description="The default field's rows are looped (the robot is moved back to the row start at "
                    "row_length, odometry and clock going on). Everything after --ros-args goes to the "
                    "perception and controller nodes. Exit code 1 when the verdict fails.")
    p.add_argument("--minutes", type=float, default=30.0, help="minutes of driving measured (default 30)")
    p.add_argument("--out", type=Path, default=Path("soak_out"), help="folder for soak.md, soak.json, graph.log")
    p.add_argument("--scenario", default=None, help="scenario YAML or name whose rows run on (default: default)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="scenario override")
    p.add_argument("--realtime", action="store_true",
                   help="the simulator publishes at the camera's rate whether or not perception keeps up "
                        "(default: lockstep, each frame waits for its answer)")
    add_flags(p, SoakLimits, "limit", "what the soak may show and still pass")
    p.set_defaults(func=cmd_soak)

    p = verbs.verb("demo", help="one headless sim-in-the-loop trial: errors, plot and GIF")
    p.add_argument("--out", type=Path, default=Path("demo_out"))
    p.add_argument("--heading", type=float, default=15.0, help="initial heading (deg)")
    p.add_argument("--row-length", type=float, default=3.0, help="m of row each trial follows")
    p.add_argument("--scenario", default=None)
    p.set_defaults(func=cmd_demo)


def _scenario(name, overrides=()):
    from .scenario import load_scenario

    return load_scenario(name, list(overrides))


def cmd_check(args: argparse.Namespace) -> int:
    import yaml

    print(yaml.safe_dump(_scenario(args.scenario, args.set).to_dict(), sort_keys=False))
    return 0


def cmd_dataset(args: argparse.Namespace) -> int:
    from .dataset import write_dataset

    if args.n < 1 or args.size < 0:
        raise ConfigError("sim dataset needs --n >= 1 and --size >= 0")
    n = write_dataset(_scenario(args.scenario, args.set), args.out, args.n, args.seed, args.vary, args.size)
    print(f"wrote {n} image/label pairs to {args.out}", file=sys.stderr)
    return 0


def cmd_servoing(args: argparse.Namespace) -> int:
    from .experiment import run_servoing

    _scenario(args.scenario, args.set)  # validate before starting processes
    if args.trials < 1:
        raise ConfigError("--trials must be at least 1")
    ros_args = getattr(args, "ros_args", [])
    summary = run_servoing(args.trials, args.scenario, args.out, args.max_heading, controller_args=ros_args,
                           perception_args=ros_args, video_trial=args.video_trial, overrides=args.set)
    print(json.dumps(summary, indent=1))
    print(f"written: {args.out}/summary.json, trials.json, servoing.png", file=sys.stderr)
    return 0


def cmd_field(args: argparse.Namespace) -> int:
    from .field_experiment import run_field

    if args.trials < 1 or args.rows < 1:
        raise ConfigError("--trials and --rows must be at least 1")
    if args.fast:
        from .fast_field import run_field_fast

        if getattr(args, "ros_args", []):
            raise ConfigError("--fast runs the nodes' default parameters: --ros-args are not supported with it")
        if args.workers < 0:
            raise ConfigError("--workers must be 0 (one per core) or more")
        summary = run_field_fast(args.rows, args.trials, args.out, args.scenario, args.set, args.vary,
                                 args.at_row_end, args.start_x, args.seed, args.workers)
        print(json.dumps(summary, indent=1))
        print(f"written: {args.out}/summary.json, trials.json", file=sys.stderr)
        return 0
    summary = run_field(args.rows, args.trials, args.out, args.scenario, args.set, args.vary, args.at_row_end,
                        args.start_x, args.seed, None if args.gif_trial < 0 else args.gif_trial,
                        getattr(args, "ros_args", []))
    print(json.dumps(summary, indent=1))
    print(f"written: {args.out}/summary.json, trials.json, paths.png, field.gif", file=sys.stderr)
    return 0


def camera_size(text: str) -> tuple[int, int]:
    w, sep, h = text.lower().partition("x")
    if not sep or not w.isdigit() or not h.isdigit() or int(w) < 16 or int(h) < 16:
        raise ConfigError(f"--size must look like 320x180 (16 px or more each), got {text!r}")
    return int(w), int(h)


def cmd_endurance(args: argparse.Namespace) -> int:
    from .endurance import run_endurance

    width, height = camera_size(args.size)
    if not args.rate > 0 or args.workers < 0 or args.max_fields < 1:
        raise ConfigError("--rate must be > 0, --workers 0 or more and --max-fields at least 1")
    command = "croprow experiment endurance " + " ".join(sys.argv[3:]) if len(sys.argv) > 3 else ""
    summary = run_endurance(args.km, args.fields, args.out, args.seed, args.workers,
                            {"rate": args.rate, "width": width, "height": height}, args.cluster, args.max_fields,
                            command)
    print((args.out / "endurance.md").read_text())
    print(f"written: {args.out}/endurance.md, endurance.json", file=sys.stderr)
    return 0 if summary["fields"] else 1


def cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep import DEFAULT_GRID, parse_point, run_sweep

    if args.trials < 1:
        raise ConfigError("--trials must be at least 1")
    points = [parse_point(p) for p in args.point] if args.point else DEFAULT_GRID
    for _, overrides in points:  # validate every point before starting processes
        _scenario(args.scenario, overrides)
    rows = run_sweep(points, args.trials, args.out, args.scenario, getattr(args, "ros_args", []))
    from .sweep import markdown

    print(markdown(rows, args.trials))
    print(f"written: {args.out}/sweep.md, sweep.json, sweep.png", file=sys.stderr)
    return 0


def cmd_bench_sim(args: argparse.Namespace) -> int:
    import time

    import numpy as np

    from .simulation import Simulation

    if args.frames < 1:
        raise ConfigError("--frames must be at least 1")
    sc = _scenario(args.scenario)
    sim = Simulation(sc)
    sim.reset(0.0, 0.0, 5.0)
    sim.command(0.4, 0.05)
    for _ in range(5):
        sim.render()
    times = []
    for _ in range(args.frames):
        t0 = time.perf_counter()
        sim.render()
        times.append(time.perf_counter() - t0)
        sim.step(1 / sc.camera.rate)
    sim.close()
    t = np.array(times) * 1000
    res = {"scenario": sc.name, "resolution": f"{sc.camera.width}x{sc.camera.height}",
           "plants": len(sim.field.plants), "fps": float(1000 / np.median(t)), "ms_median": float(np.median(t)),
           "ms_p90": float(np.percentile(t, 90))}
    print(json.dumps(res) if args.json else
          f"{res['scenario']}: {res['plants']} plants at {res['resolution']}: {res['fps']:.1f} frames/s "
          f"(median {res['ms_median']:.1f} ms, p90 {res['ms_p90']:.1f} ms)")
    return 0


def cmd_soak(args: argparse.Namespace) -> int:
    from .soak import run_soak
    from .soak_metrics import SoakLimits

    limits = from_flags(args, SoakLimits, "limit")
    result = run_soak(args.minutes, args.out, args.scenario, args.set, limits, args.realtime,
                      getattr(args, "ros_args", []), getattr(args, "ros_args", []))
    v = result["verdict"]
    print((args.out / "soak.md").read_text())
    print(f"written: {args.out}/soak.md, soak.json, graph.log", file=sys.stderr)
    if not v["passed"]:
        print(f"croprow bench soak: FAIL: {'; '.join(v['failures'])}", file=sys.stderr)
        return 1
    print(f"croprow bench soak: PASS ({args.minutes:g} min)", file=sys.stderr)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from .experiment import run_servoing

    out = args.out
    summary = run_servoing(2, args.scenario, out, max_heading=args.heading, video_trial=0,
                           overrides=[f"field.row_length={args.row_length}"])
    print("\ncroprow demo — headless sim-in-the-loop visual servoing (2 trials, ±%.0f°, %.0f m row)"
          % (args.heading, args.row_length))
    print(f"  mean |Δθ|     {summary['mean_abs_dtheta_deg']:.2f}°")
    print(f"  mean |ΔL|     {summary['mean_abs_lateral_cm']:.2f} cm")
    print(f"  settling      {summary['mean_settling_frames']} frames")
    print(f"  departures    {summary['departures']}")
    print(f"  written: {out}/servoing.png (traces), {out}/camera.gif (camera view + overlay), {out}/summary.json")
    return 0
