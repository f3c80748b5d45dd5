"""End to end on a simulated field: the real graph (sim node in-process, perception and controller as
processes on DDS) drives to a row end, turns in the headland, drives the next row and stops at its end."""
from __future__ import annotations

import json

import pytest

from croprow_sim.field_experiment import run_field, trial_overrides


def test_trial_overrides_cycle_through_the_grid_with_a_new_seed_each():
    sets = trial_overrides(["field.row_length=4"], ["field.row_spacing=0.5,0.75", "field.curvature=0,0.04"], 5, 3)
    assert sets[0] == ["field.row_length=4", "field.row_spacing=0.5", "field.curvature=0", "field.seed=3"]
    assert sets[3] == ["field.row_length=4", "field.row_spacing=0.75", "field.curvature=0.04", "field.seed=6"]
    assert sets[4][1:3] == ["field.row_spacing=0.5", "field.curvature=0"]


def test_experiment_field_needs_rows_that_end(tmp_path):
    from croprow_msgs_py.errors import ConfigError

    with pytest.raises(ConfigError, match="row_extension=0"):
        run_field(1, 1, tmp_path, "default", progress=False)


def test_one_row_end_one_turn_and_the_next_row(tmp_path):
    summary = run_field(2, 1, tmp_path, "field", ["field.row_length=3.0", "field.row_count=5"], at_row_end="turn_left",
                        start_x=0.2, gif_trial=None, progress=False)
    trial = json.loads((tmp_path / "trials.json").read_text())[0]
    assert summary["rows_completed"] == 2, trial
    stops = trial["row_end_stop_errors_m"]
    assert all(-0.2 <= e <= 0.5 for e in stops), stops  # the base stops by the last plant, each time
    assert summary["entries"] == 1 and summary["correct_row_rate"] == 1.0, trial["entries"]
    assert summary["reentry_lateral_cm"]["max"] <= 5.0 and summary["reentry_heading_deg"]["max"] <= 3.0, trial
    assert summary["departures"] == 0 and summary["turns_inside_headland"], trial
    assert trial["final_state"] == "done"
    assert (tmp_path / "paths.png").stat().st_size > 10_000
