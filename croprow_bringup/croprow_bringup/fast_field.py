"""``croprow experiment field --fast``: the same field trials (fields, seeds, mission) in the in-process
loop (``fastloop``) instead of the DDS graph, in worker processes; the same summary.json and trials.json."""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from croprow_msgs_py.errors import ConfigError
from croprow_sim.field_metrics import summarise, trial_metrics
from croprow_sim.scenario import from_dict, load_scenario

from .field_experiment import first_seed, trial_overrides


def _trial(loop, task: dict) -> dict:
    from croprow_sim.field import generate_field

    from .fastloop import drive_field

    sc = from_dict(task["scenario"])
    t0, c0 = time.perf_counter(), time.process_time()
    frames = drive_field(loop, sc, task["rows"], task["start_x"], task["at_row_end"])
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    m = trial_metrics(generate_field(sc.field), frames)
    m.update(sim_s=frames[-1].t - frames[0].t, wall_s=wall, cpu_s=cpu, frames=len(frames))
    return m


def run_field_fast(rows: int, trials: int, out: Path, scenario: str | None = None,
                   overrides: list[str] | None = None, vary: list[str] | None = None,
                   at_row_end: str = "serpentine", start_x: float | None = None, seed: int | None = None,
                   workers: int = 0, log=sys.stderr) -> dict:
    from .pool import run_tasks

    out.mkdir(parents=True, exist_ok=True)
    sets = trial_overrides(overrides or [], vary or [], trials, first_seed(scenario, overrides, seed))
    scenarios = [load_scenario(scenario, s) for s in sets]
    if any(sc.field.row_extension > 0 for sc in scenarios):
        raise ConfigError("experiment field needs rows that end: set field.row_extension=0 (the field scenario does)")
    tasks = [{"scenario": sc.to_dict(), "rows": rows, "at_row_end": at_row_end,
              "start_x": start_x if start_x is not None else (0.3 if at_row_end != "stop" else
                                                                sc.field.row_length - 3.5)} for sc in scenarios]
    t0 = time.perf_counter()
    per_trial = []
    for k, m in enumerate(run_tasks(_trial, tasks, workers)):
        m.update(trial=k, overrides=sets[k])
        per_trial.append(m)
        print(f"trial {k + 1}/{trials}: rows {m['rows_completed']}, stops "
              f"{', '.join(f'{e:+.2f}' for e in m['row_end_stop_errors_m'])} m", file=log)
    wall = time.perf_counter() - t0
    summary = summarise(per_trial, scenarios[0].field.headland_width)
    sim_s = sum(m["sim_s"] for m in per_trial)
    cpu_s = sum(m["cpu_s"] for m in per_trial)
    summary.update(cpu_s=cpu_s, real_time_factor_per_core=sim_s / cpu_s,
                   at_row_end=at_row_end, rows_per_trial=rows, scenario=scenarios[0].name, vary=vary or [],
                   loop="fast", wall_s=wall, sim_s=sim_s, real_time_factor=sim_s / wall)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    (out / "trials.json").write_text(json.dumps(per_trial, indent=1))
    return summary
