"""End to end on a simulated field: the real graph (sim node in-process, perception and controller as
processes on DDS) drives to a row end, turns in the headland, drives the next row and stops at its end."""
from __future__ import annotations

import json

import pytest

from croprow_bringup.field_experiment import run_field, trial_overrides

pytestmark = [pytest.mark.unit]


def test_trial_overrides_cycle_through_the_grid_with_a_new_seed_each():
    sets = trial_overrides(["field.row_length=4"], ["field.row_spacing=0.5,0.75", "field.curvature=0,0.04"], 5, 3)
    assert sets[0] == ["field.row_length=4", "field.row_spacing=0.5", "field.curvature=0", "field.seed=3"]
    assert sets[3] == ["field.row_length=4", "field.row_spacing=0.75", "field.curvature=0.04", "field.seed=6"]
    assert sets[4][1:3] == ["field.row_spacing=0.5", "field.curvature=0"]


def test_the_first_trials_seed_is_the_scenario_files_unless_seed_is_given(tmp_path):
    from croprow_bringup.cli import build_parser
    from croprow_bringup.field_experiment import first_seed

    scenario = tmp_path / "mine.yaml"
    scenario.write_text("field:\n  seed: 42\n  row_extension: 0\n")
    args = build_parser().parse_args(["experiment", "field", "--scenario", str(scenario)])
    assert first_seed(args.scenario, args.set, args.seed) == 42  # --seed's default does not replace the file's
    args = build_parser().parse_args(["experiment", "field", "--scenario", str(scenario), "--set", "field.seed=5"])
    assert first_seed(args.scenario, args.set, args.seed) == 5
    args = build_parser().parse_args(["experiment", "field", "--scenario", str(scenario), "--seed", "3"])
    assert first_seed(args.scenario, args.set, args.seed) == 3
    assert first_seed("field", [], None) == 1  # the field scenario: what --seed's old default gave
    assert trial_overrides([], [], 2, first_seed(str(scenario), [], None))[1] == ["field.seed=43"]


@pytest.mark.graph
@pytest.mark.sim
def test_experiment_field_needs_rows_that_end(tmp_path):
    from croprow_msgs_py.errors import ConfigError

    with pytest.raises(ConfigError, match="row_extension=0"):
        run_field(1, 1, tmp_path, "default", progress=False)


# field seed 4: headland lines in the last metre of the row can turn the base into the row beyond the next
# (mission.PAST_END keeps them from steering)
@pytest.mark.parametrize("seed", [1, 4])
@pytest.mark.graph
@pytest.mark.sim
def test_one_row_end_one_turn_and_the_next_row(tmp_path, seed):
    summary = run_field(2, 1, tmp_path, "field", ["field.row_length=3.0", "field.row_count=5"], at_row_end="turn_left",
                        start_x=0.2, seed=seed, gif_trial=None, progress=False)
    trial = json.loads((tmp_path / "trials.json").read_text())[0]
    assert summary["rows_completed"] == 2, trial
    stops = trial["row_end_stop_errors_m"]
    assert all(-0.2 <= e <= 0.5 for e in stops), stops  # the base stops by the last plant, each time
    assert summary["entries"] == 1 and summary["correct_row_rate"] == 1.0, trial["entries"]
    assert summary["reentry_lateral_cm"]["max"] <= 5.0 and summary["reentry_heading_deg"]["max"] <= 3.0, trial
    assert summary["departures"] == 0 and summary["turns_inside_headland"], trial
    assert trial["final_state"] == "done"
    assert (tmp_path / "paths.png").stat().st_size > 10_000


def test_field_metrics_of_a_known_path():
    import math

    from croprow_sim.field import FieldParams, generate_field
    from croprow_sim.field_metrics import Frame, trial_metrics

    fld = generate_field(FieldParams(row_length=3.0, row_extension=0.0, row_count=3, plant_jitter=0.0))
    r = fld.central_row
    first, last = fld.row_extent(r)
    y0, y1 = fld.row_offsets[r], fld.row_offsets[r + 1]
    frames, t = [], 0.0

    def add(x, y, yaw, state, done):
        nonlocal t
        frames.append(Frame(t, x, y, yaw, state, done))
        t += 0.1

    for x in [0.5 + 0.05 * k for k in range(int((last + 0.1 - 0.5) / 0.05) + 1)]:
        add(x, y0, 0.0, "follow", 0)
    add(last + 0.1, y0, 0.0, "turn", 1)  # stopped 0.1 m past the last plant
    add(last + 0.9, y0, math.pi / 2, "turn", 1)
    add(last + 0.9, y1 + 0.02, math.pi, "enter", 1)
    for x in [last + 0.9 - 0.05 * k for k in range(int((last + 1.0 - first) / 0.05))]:
        add(x, y1 + 0.02, math.pi, "enter" if x > last - 1.6 else "follow", 1)
    add(first - 0.05, y1 + 0.02, math.pi, "done", 2)
    m = trial_metrics(fld, frames)
    assert m["rows_completed"] == 2
    assert m["row_end_stop_errors_m"] == [pytest.approx(0.1, abs=1e-6), pytest.approx(0.05, abs=0.03)]
    (entry,) = m["entries"]
    assert entry["correct"] and entry["lateral_cm"] == pytest.approx(2.0, abs=0.01) and entry["heading_deg"] < 1e-6
    assert not m["departed"] and m["max_headland_m"] == pytest.approx(0.9 + 0.495, abs=0.01)  # body ahead
    frames.insert(5, Frame(0.45, 1.0, y0 + 0.31, 0.0, "follow", 0))  # 31 cm off the row inside the crop
    assert trial_metrics(fld, frames)["departed"]
