"""Verbs of the simulator: sim dataset|check, bench sim (the closed-loop experiments are croprow_bringup's)."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from croprow_msgs_py.errors import ConfigError
from croprow_msgs_py.plugins import Verbs, examples, renamed


def register(verbs: Verbs) -> None:
    s = verbs.group("sim", help="simulator tools")
    p = s.add_parser("dataset", help="render image/label pairs in the CRDLD layout",
                     epilog=examples("croprow sim dataset --frames 600 --vary --seed 1 --out sim_data",
                                     "croprow sim dataset --frames 400 --vary --seed 7 --set field.row_extension=0 "
                                     "--out simheld7"))
    p.add_argument("--frames", type=int, default=200, help="image/label pairs to render (default 200)")
    renamed(p, "--n", "--frames")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="folder for image/ and label/")
    p.add_argument("--scenario", default=None, help="scenario YAML or name (default, hard)")
    p.add_argument("--vary", action="store_true", help="randomise field, light and soil per image (for training)")
    p.add_argument("--seed", type=int, default=0, help="the first image's field seed (default 0)")
    p.add_argument("--size", type=int, default=512, help="square output side, as CRDLD (0 = camera size)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="scenario override")
    p.set_defaults(func=cmd_dataset)

    p = s.add_parser("check", help="validate a scenario file and print it",
                     epilog=examples("croprow sim check hard",
                                     "croprow sim check my_field.yaml --set field.curvature=0.05"))
    p.add_argument("scenario", help="scenario YAML or name (default, hard, field)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="scenario override")
    p.set_defaults(func=cmd_check)

    p = verbs.group("bench", help="benchmarks that print figures").add_parser(
        "sim", help="rendered frames/s at the scenario's resolution",
        epilog=examples("croprow bench sim", "croprow bench sim --scenario hard --frames 200 --json"))
    p.add_argument("--scenario", default=None, help="scenario YAML or name (default, hard, field)")
    p.add_argument("--frames", type=int, default=90, help="frames timed (default 90)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_bench_sim)



def _scenario(name, overrides=()):
    from .scenario import load_scenario

    return load_scenario(name, list(overrides))


def cmd_check(args: argparse.Namespace) -> int:
    import yaml

    print(yaml.safe_dump(_scenario(args.scenario, args.set).to_dict(), sort_keys=False))
    return 0


def cmd_dataset(args: argparse.Namespace) -> int:
    from .dataset import write_dataset

    if args.frames < 1 or args.size < 0:
        raise ConfigError("sim dataset needs --frames >= 1 and --size >= 0")
    n = write_dataset(_scenario(args.scenario, args.set), args.out, args.frames, args.seed, args.vary, args.size)
    print(f"wrote {n} image/label pairs to {args.out}", file=sys.stderr)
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
