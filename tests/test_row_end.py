"""End of the row (croprow_perception/rowline/row_end.py): the pieces on numbers, then the trained network
on rendered fields (MuJoCo): a row that ends, a 1 m gap that is no end, grass in the headland."""
from __future__ import annotations

import numpy as np
import pytest

from croprow_perception.rowline.row_end import end_of_first_row, row_segments
from croprow_sim.field import generate_field
from croprow_sim.scenario import load_scenario
from croprow_sim.simulation import Simulation

pytestmark = [pytest.mark.unit]

FIELD = ["field.row_extension=0", "field.row_length=6", "field.row_count=7"]


def test_runs_shorter_than_a_plant_row_segment_are_weeds_and_gaps_join():
    xs = np.concatenate([np.arange(1.2, 3.0, 0.05), [3.6, 3.62], np.arange(4.2, 5.0, 0.05)])
    segments = row_segments(xs)
    assert segments == [(1.2, pytest.approx(2.95)), (4.2, pytest.approx(4.95))]  # the 2-sample blob is gone
    assert end_of_first_row(segments, max_gap_m=1.0) == pytest.approx(2.95)  # a 1.25 m gap: the first row ends
    assert end_of_first_row(segments, max_gap_m=1.5) == pytest.approx(4.95)  # joined: a gap, not an end
    assert end_of_first_row([], 1.0) is None


@pytest.fixture(scope="module")
def detector():
    from croprow_perception.detector import CropRowDetector, DetectorConfig

    return CropRowDetector(DetectorConfig(threads=2))


def _end_seen(detector, sim: Simulation, x: float):
    sim.reset(x)
    return detector.detect(sim.render()).to_line()


AHEAD = (2.4, 3.5, 4.5)
FIELD_SEEDS = (0, 1, 2, 3)


@pytest.fixture(scope="module")
def row_end_views(detector):
    """{(field seed, metres ahead): the line} — the robot that far before the central row's last plant on
    four fields (plants, weeds and soil drawn from the seed): one field's view can pass or fail by where
    its last plants fell, four say what the model does (over eight fields a shipped model can miss 0.15 m
    on one or two views)."""
    views = {}
    for seed in FIELD_SEEDS:
        sim = Simulation(load_scenario("default", FIELD + [f"field.seed={seed}"]))
        try:
            last = sim.field.row_extent(sim.field.central_row)[1]
            for ahead in AHEAD:
                views[seed, ahead] = _end_seen(detector, sim, last - ahead)
        finally:
            sim.close()
    return views


@pytest.mark.slow
def test_the_end_of_a_row_is_found_on_every_field_within_a_plant_and_a_mask_row(row_end_views):
    """An estimate is off by whole mask rows (up to 0.14 m at 4.5 m with the default's 112 of them, 0.09 m
    with 160) and whole plants (0.16 m apart: a far one missed or one more seen)."""
    for (seed, ahead), line in row_end_views.items():
        assert line.has_row_end and line.row_end_confidence == pytest.approx(1.0), (seed, ahead)
        assert line.row_end_m == pytest.approx(ahead, abs=0.25), (seed, ahead)  # measured: ≤ 0.17 m (224x160: ≤ 0.11 m)
        assert line.row_spacing_m == pytest.approx(0.60, abs=0.03), (seed, ahead)


@pytest.mark.parametrize("ahead", AHEAD)
@pytest.mark.slow
def test_over_four_fields_the_end_is_placed_within_a_tenth_of_a_metre(row_end_views, ahead):
    errors = [abs(row_end_views[seed, ahead].row_end_m - ahead) for seed in FIELD_SEEDS]
    assert np.mean(errors) <= 0.10, errors  # measured: 0.044 / 0.089 / 0.070 m at 2.4 / 3.5 / 4.5 m
    # (the 224x160 network: 0.066 / 0.084 / 0.048)


@pytest.mark.sim
def test_a_one_metre_gap_in_the_row_is_never_an_end(detector):
    sc = load_scenario("default", ["field.row_count=7"])
    sim = Simulation(sc)
    row = sim.field.central_row
    sim.field.plants = [p for p in sim.field.plants if not (p.row == row and 4.0 <= p.x <= 5.0)]
    try:
        for x in np.arange(0.0, 3.6, 0.3):  # the gap from 4.0 m ahead down to 0.4 m ahead (out of view)
            line = _end_seen(detector, sim, float(x))
            assert not line.has_row_end, (x, line.row_end_m)
    finally:
        sim.close()


@pytest.mark.sim
def test_grass_in_the_headland_is_not_more_row(detector):
    sc = load_scenario("default", FIELD + ["field.headland_weeds=12", "field.seed=4"])
    fld = generate_field(sc.field)
    assert sum(p.weed for p in fld.plants) > 100
    sim = Simulation(sc)
    try:
        last = sim.field.row_extent(sim.field.central_row)[1]
        line = _end_seen(detector, sim, last - 3.0)
        assert line.has_row_end and line.row_end_m == pytest.approx(3.0, abs=0.2)
    finally:
        sim.close()


@pytest.mark.sim
def test_the_steering_part_alone_is_what_the_whole_detection_steers_by(detector):
    """``row_curve`` (what `croprow bench perception` times as 'TSM + curve') is the first part of
    ``locate``: the same line and ground row, without the row end and the spacing."""
    sim = Simulation(load_scenario("default", ["field.curvature=0.04"]))
    try:
        sim.reset(1.0)
        rgb = sim.render()
    finally:
        sim.close()
    prob = detector.segment(rgb)
    size = (rgb.shape[1], rgb.shape[0])
    whole = detector.locate(prob, size)
    part = detector.row_curve(prob, size)
    assert part.ground is not None and part.ground == whole.ground
    assert part.line.scaled(*size) == whole.line
