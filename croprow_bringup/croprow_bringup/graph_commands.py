"""Verbs that run the whole graph (perception, controller and the simulator or a stand-in camera as
processes): experiment servoing|sweep|field|endurance, bench graph|transport|soak, demo."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from croprow_msgs_py.config import add_flags, from_flags
from croprow_msgs_py.errors import ConfigError
from croprow_msgs_py.plugins import Verbs, examples, renamed


def register(verbs: Verbs) -> None:
    e = verbs.group("experiment", help="closed-loop experiments")
    p = e.add_parser("servoing", help="the paper's visual-servoing trials in the sim, full node graph",
                     description="Everything after --ros-args goes to the perception and controller nodes "
                                 "(e.g. --ros-args -p tsm.near_strip_start:=0.0 -p ki:=0.5).",
                     epilog=examples("croprow experiment servoing --trials 10 --scenario hard --out servoing_hard",
                                     "croprow experiment servoing --trials 4 --gif-trial 0 --ros-args -p ki:=0.5"))
    p.add_argument("--trials", type=int, default=20, help="trials (default 20)")
    p.add_argument("--scenario", default=None, help="scenario YAML or name (default, hard, field)")
    p.add_argument("--out", type=Path, default=Path("servoing_out"), metavar="DIR",
                   help="folder for summary.json, trials.json, servoing.png (default servoing_out)")
    p.add_argument("--max-heading", type=float, default=20.0, help="largest initial heading (deg)")
    p.add_argument("--gif-trial", type=int, default=None, help="write camera.gif of this trial (0-based; default none)")
    renamed(p, "--video-trial", "--gif-trial")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="scenario override")
    p.set_defaults(func=cmd_servoing)

    p = e.add_parser("sweep", help="servoing trials over a grid of field conditions → table + plot",
                     description="Everything after --ros-args goes to the perception and controller nodes.",
                     epilog=examples("croprow experiment sweep --trials 2 --out sweep_out",
                                     "croprow experiment sweep --point 'wide: field.row_spacing=0.75' "
                                     "--point 'narrow: field.row_spacing=0.45' --out sweep_spacing"))
    p.add_argument("--trials", type=int, default=4, help="trials per point")
    p.add_argument("--scenario", default=None, help="base scenario (default: default)")
    p.add_argument("--point", action="append", default=None, metavar="'LABEL: SECTION.KEY=VALUE; …'",
                   help="a grid point (repeat); default: curvature ±0.05, spacing 0.45/0.75 m, plants 2/15 cm, "
                        "weeds 20/m², gaps 20 %%")
    p.add_argument("--out", type=Path, default=Path("sweep_out"), metavar="DIR",
                   help="folder for sweep.md, sweep.json, sweep.png (default sweep_out)")
    p.set_defaults(func=cmd_sweep)

    p = e.add_parser("field", help="whole fields: row ends, headland turns, next rows (full node graph)",
                     description="Each trial is a new field (field.seed = the first trial's seed + trial, and the next "
                                 "combination of --vary). Everything after --ros-args goes to the perception "
                                 "and controller nodes (e.g. --ros-args -p mission.end_offset_m:=0.2).",
                     epilog=examples("croprow experiment field --rows 4 --trials 10 --out field_out",
                                     "croprow experiment field --at-row-end stop --trials 6 "
                                     "--vary field.curvature=0,0.05 --out stops"))
    p.add_argument("--rows", type=int, default=4, help="rows to drive per trial (serpentine)")
    p.add_argument("--trials", type=int, default=10, help="trials, each a new field (default 10)")
    p.add_argument("--at-row-end", default="serpentine", choices=("stop", "serpentine", "turn_left", "turn_right"),
                   help="what the controller does at a row's end (default serpentine)")
    p.add_argument("--scenario", default="field", help="scenario YAML or name (default: field)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="scenario override")
    p.add_argument("--vary", action="append", default=[], metavar="SECTION.KEY=V1,V2,…",
                   help="values the trials cycle through (repeat for a grid), e.g. field.row_spacing=0.5,0.75")
    p.add_argument("--start-x", type=float, default=None,
                   help="start position along the first row (m; default 0.3, or 3.5 m before the end for stop)")
    p.add_argument("--seed", type=int, default=None,
                   help="field seed of the first trial (default: the scenario's field.seed; the field scenario's is 1)")
    p.add_argument("--gif-trial", type=int, default=0, help="write field.gif of this trial (0-based; -1 = none)")
    p.add_argument("--out", type=Path, default=Path("field_out"), metavar="DIR",
                   help="folder for summary.json, trials.json, paths.png, field.gif (default field_out)")
    p.add_argument("--fast", action="store_true",
                   help="the same trials in one process per worker without DDS (croprow_bringup/fastloop.py): "
                        "summary.json and trials.json, no plots; --ros-args are refused")
    p.add_argument("--workers", type=int, default=0, help="--fast: worker processes (0 = one per core)")
    p.set_defaults(func=cmd_field)

    p = e.add_parser("endurance", help="fields drawn from a distribution, driven serpentine in the fast loop until "
                                        "--km: interventions, km per intervention, cross-track error",
                     description="Each field is drawn from --fields (a YAML of ranges; shipped: default, hard in "
                                 "croprow_sim/scenarios/endurance) and driven in the in-process loop "
                                 "(croprow_bringup/fastloop.py) by the nodes' default parameters; after each "
                                 "intervention the robot is put back on its row (croprow_bringup/endurance.py).",
                     epilog=examples("croprow experiment endurance --km 10 --fields default --out endurance_out",
                                     "croprow experiment endurance --km 2 --fields hard --cluster local --out hard"))
    p.add_argument("--km", type=float, required=True, help="distance to drive (the last field is driven whole)")
    p.add_argument("--fields", default="default", help="distribution YAML or a shipped name (default, hard)")
    p.add_argument("--seed", type=int, default=0, help="seed of the run: field k is drawn from (seed, k)")
    p.add_argument("--workers", type=int, default=0, help="worker processes (0 = one per core)")
    p.add_argument("--rate", type=float, default=10.0, help="camera rate in Hz (the graph's is 30)")
    p.add_argument("--size", default="320x180", help="rendered camera frame, WIDTHxHEIGHT")
    p.add_argument("--cluster", default=None, metavar="ADDRESS",
                   help="run the fields on a Ray cluster (ray.init(address=ADDRESS); 'local' starts one here)")
    p.add_argument("--max-fields", type=int, default=100000, help="stop after this many fields whatever --km says")
    p.add_argument("--out", type=Path, default=Path("endurance_out"), metavar="DIR",
                   help="folder for endurance.md, endurance.json, interventions/ (default endurance_out)")
    p.set_defaults(func=cmd_endurance)

    bench = verbs.group("bench", help="benchmarks that print figures")
    b = bench.add_parser("graph", help="camera stamp → cmd_vel latency and rate at 30 Hz over DDS",
                         description="Everything after --ros-args goes to the perception node "
                                     "(e.g. --ros-args -p threads:=1 -p publish_overlay:=true).",
                         epilog=examples("croprow bench graph", "croprow bench graph --duration 20 --publisher outside",
                                         "croprow bench graph --matrix --json"))
    b.add_argument("--duration", type=float, default=10.0, help="seconds of camera frames measured (default 10)")
    renamed(b, "--seconds", "--duration")
    b.add_argument("--rate", type=float, default=30.0, help="camera frame rate, Hz (default 30)")
    b.add_argument("--width", type=int, default=640, help="camera image width (rgb8)")
    b.add_argument("--height", type=int, default=360, help="camera image height")
    b.add_argument("--compressed", action="store_true", help="feed JPEG CompressedImage frames instead of rgb8")
    b.add_argument("--publisher", choices=("inside", "outside", "outside-profile"), default="inside",
                   help="inside: this process publishes with croprow's DDS profile; outside: a stand-in camera "
                        "driver in its own process on stock DDS settings, as on a robot; outside-profile: that "
                        "driver with croprow's profile (croprow dds env)")
    b.add_argument("--dds", choices=("loopback", "network", "system"), default="loopback",
                   help="the croprow nodes' DDS profile, as 'croprow launch --dds'")
    b.add_argument("--matrix", action="store_true",
                   help="every combination of publisher × rgb8/JPEG × 640x360/1280x720, one table")
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=cmd_bench_graph)

    b = bench.add_parser("transport", help="camera frames that reach a subscriber with nothing behind it "
                                           "(what DDS alone loses)",
                         epilog=examples("croprow bench transport",
                                         "croprow bench transport --publisher outside-profile --duration 20"))
    b.add_argument("--duration", type=float, default=10.0, help="seconds of camera frames measured (default 10)")
    renamed(b, "--seconds", "--duration")
    b.add_argument("--rate", type=float, default=30.0, help="camera frame rate, Hz (default 30)")
    b.add_argument("--width", type=int, default=1280, help="camera image width (default 1280)")
    b.add_argument("--height", type=int, default=720, help="camera image height (default 720)")
    b.add_argument("--compressed", action="store_true", help="JPEG on <topic>/compressed")
    b.add_argument("--publisher", choices=("inside", "outside", "outside-profile"), default="outside")
    b.add_argument("--dds", choices=("loopback", "network", "system"), default="loopback",
                   help="the subscriber's DDS profile")
    b.add_argument("--deserialize", action="store_true", help="take messages (rclpy conversion), not bytes")
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=cmd_bench_transport)

    from croprow_sim.soak_metrics import SoakLimits

    p = bench.add_parser(
        "soak", help="the armed graph driving in the simulator for a while: per-minute rate, latency, the "
                     "nodes' RSS, threads and open fds, stops; fails on growth, a falling rate or a stop",
        description="The default field's rows are looped (the robot is moved back to the row start at "
                    "row_length, odometry and clock going on). Everything after --ros-args goes to the "
                    "perception and controller nodes. Exit code 1 when the verdict fails.",
        epilog=examples("croprow bench soak --duration 1800 --out soak_30min",
                        "croprow bench soak --duration 180 --set field.row_length=2 --out soak_3min"))
    p.add_argument("--duration", type=float, default=1800.0,
                   help="seconds of driving measured, in whole minutes of figures (default 1800 s: 30 min)")
    renamed(p, "--minutes", "--duration")
    p.add_argument("--out", type=Path, default=Path("soak_out"), metavar="DIR",
                   help="folder for soak.md, soak.json, graph.log (default soak_out)")
    p.add_argument("--scenario", default=None, help="scenario YAML or name whose rows run on (default: default)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="scenario override")
    p.add_argument("--realtime", action="store_true",
                   help="the simulator publishes at the camera's rate whether or not perception keeps up "
                        "(default: lockstep, each frame waits for its answer)")
    add_flags(p, SoakLimits, "limit", "what the soak may show and still pass")
    p.set_defaults(func=cmd_soak)

    p = verbs.verb("demo", help="one headless sim-in-the-loop trial: errors, plot and GIF",
                   epilog=examples("croprow demo", "croprow demo --heading 10 --out demo_out"))
    p.add_argument("--out", type=Path, default=Path("demo_out"), metavar="DIR",
                   help="folder for summary.json, servoing.png, camera.gif (default demo_out)")
    p.add_argument("--heading", type=float, default=15.0, help="initial heading (deg)")
    p.add_argument("--row-length", type=float, default=3.0, help="m of row each trial follows")
    p.add_argument("--scenario", default=None, help="scenario YAML or name (default, hard, field)")
    p.set_defaults(func=cmd_demo)



def _scenario(name, overrides=()):
    from croprow_sim.scenario import load_scenario

    return load_scenario(name, list(overrides))


def _check_stream(args: argparse.Namespace, verb: str) -> None:
    """The camera stream a graph/transport bench publishes must be one."""
    if args.duration <= 0 or args.rate <= 0 or min(args.width, args.height) < 16:
        raise ConfigError(f"bench {verb} needs --duration > 0, --rate > 0 and an image of at least 16x16 px")


def _print_result(result: dict, as_json: bool) -> int:
    table = result.pop("table")
    print(json.dumps(result) if as_json else table)
    return 0


def cmd_bench_graph(args: argparse.Namespace) -> int:
    from .graph_bench import bench_graph

    _check_stream(args, "graph")
    ros_args = getattr(args, "ros_args", [])
    if args.matrix:
        from tqdm import tqdm

        from .graph_bench import MATRIX, matrix_table

        rows = [bench_graph(seconds=args.duration, rate=args.rate, width=w, height=h, perception_args=ros_args,
                            compressed=c, publisher=p, dds=args.dds)
                for p, c, (w, h) in tqdm(MATRIX, desc="bench graph")]
        for r in rows:
            r.pop("table")
        print("\n".join(json.dumps(r) for r in rows) if args.json else matrix_table(rows))
        return 0
    return _print_result(bench_graph(seconds=args.duration, rate=args.rate, width=args.width, height=args.height,
                                     perception_args=ros_args, compressed=args.compressed,
                                     publisher=args.publisher, dds=args.dds), args.json)


def cmd_bench_transport(args: argparse.Namespace) -> int:
    from .graph_bench import bench_transport

    _check_stream(args, "transport")
    return _print_result(bench_transport(args.duration, args.rate, args.width, args.height, args.compressed,
                                         args.publisher, args.dds, args.deserialize), args.json)


def cmd_servoing(args: argparse.Namespace) -> int:
    from .experiment import run_servoing

    _scenario(args.scenario, args.set)  # validate before starting processes
    if args.trials < 1:
        raise ConfigError("--trials must be at least 1")
    ros_args = getattr(args, "ros_args", [])
    summary = run_servoing(args.trials, args.scenario, args.out, args.max_heading, controller_args=ros_args,
                           perception_args=ros_args, video_trial=args.gif_trial, overrides=args.set)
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


def cmd_soak(args: argparse.Namespace) -> int:
    from croprow_sim.soak_metrics import SoakLimits

    from .soak import run_soak

    limits = from_flags(args, SoakLimits, "limit")
    if not args.duration > 0:
        raise ConfigError("--duration must be > 0")
    result = run_soak(args.duration / 60, args.out, args.scenario, args.set, limits, args.realtime,
                      getattr(args, "ros_args", []), getattr(args, "ros_args", []))
    v = result["verdict"]
    print((args.out / "soak.md").read_text())
    print(f"written: {args.out}/soak.md, soak.json, graph.log", file=sys.stderr)
    if not v["passed"]:
        print(f"croprow bench soak: FAIL: {'; '.join(v['failures'])}", file=sys.stderr)
        return 1
    print(f"croprow bench soak: PASS ({args.duration / 60:g} min)", file=sys.stderr)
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
