"""The in-process closed loop (croprow_bringup/fastloop.py) and the endurance run built on it
(croprow_bringup/endurance.py): its pieces without rendering, one rendered endurance field, and the loop's
agreement with the DDS graph on two fields."""
from __future__ import annotations

import json
import math

import pytest

from croprow_bringup import endurance as en
from croprow_bringup.fastloop import as_sent, stamp_of
from croprow_msgs_py.errors import ConfigError
from croprow_msgs_py.line import CropRowLine
from croprow_sim.field import FieldParams, generate_field

pytestmark = [pytest.mark.unit]


def test_the_line_reaches_the_controller_as_float32_as_over_the_graph():
    line = CropRowLine(1, 5, "cam", 320, 180, True, 100.123456789, 150.987654321, 0.81234567, row_offset_m=0.0123456789,
                       row_heading_rad=0.01, row_curvature=0.0, curve_confidence=0.9, curve_near_m=1.2,
                       curve_far_m=4.0, curve_px=((1.23456789, 2.0),))
    sent = as_sent(line)
    assert sent.lx1 != line.lx1 and abs(sent.lx1 - line.lx1) < 1e-5 and sent.width == 320
    assert math.isnan(sent.row_end_m) and sent.row_end_confidence == 0.0 and sent.found
    assert stamp_of(12.3) == (12, 300_000_000)


def test_exact_poisson_interval_and_km_per_intervention():
    lo, hi = en.poisson_interval(0)
    assert lo == 0.0 and hi == pytest.approx(3.689, abs=1e-3)
    lo, hi = en.poisson_interval(5)
    assert (lo, hi) == (pytest.approx(1.6235, abs=1e-3), pytest.approx(11.668, abs=1e-3))
    k = en.km_per_intervention(10.0, 2)
    assert k["estimate"] == 5.0 and k["low"] == pytest.approx(10 / 7.2247, rel=1e-3)
    assert k["high"] == pytest.approx(10 / 0.2422, rel=1e-3)
    assert math.isinf(en.km_per_intervention(3.0, 0)["high"])


def test_draws_follow_their_specs_and_repeat_for_a_seed():
    import numpy as np

    rng = np.random.default_rng(1)
    assert en.draw_value(0.5, rng) == 0.5
    assert 0.2 <= en.draw_value([0.2, 0.3], rng) <= 0.3
    assert en.draw_value([2, 4], rng) in (2, 3, 4)
    assert en.draw_value({"choice": ["a"]}, rng) == "a"
    assert all(0 <= v <= 1 for v in en.draw_value([[0, 0, 0], [1, 1, 1]], rng))
    for name in ("default", "hard"):
        dist = en.load_distribution(name)
        assert dist.sample(3, 7) == dist.sample(3, 7) and dist.sample(3, 7) != dist.sample(3, 8)


@pytest.mark.parametrize("text, match", [("field:\n  row_spacing: [0.7, 0.5]\n", "low end"),
                                         ("field:\n  nonsense: 3\n", "nonsense"),
                                         ("fields: {}\n", "unknown key"),
                                         ("field:\n  row_extension: 5\n", "must end"),
                                         ("field:\n  curvature: {pick: [1]}\n", "choice")])
def test_bad_distributions_are_refused_with_the_key_named(tmp_path, text, match):
    f = tmp_path / "d.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=match):
        en.load_distribution(f)


def _watch():
    fld = generate_field(FieldParams(row_spacing=0.6, row_length=5.0, row_extension=0.0, row_count=7, seed=3))
    return en._Watch(fld, 3, fld.central_row), fld


def test_a_row_without_plants_has_its_sown_extent():
    fld = generate_field(FieldParams(row_length=3.0, row_extension=0.0, row_count=5, gap_probability=1.0, seed=1))
    w = en._Watch(fld, 2, fld.central_row)
    assert tuple(w.ends[w.row]) == (0.0, 3.0) and w.row_start(w.row, 1) == pytest.approx(en.ENTRY_INTO_ROW)


def test_interventions_from_the_pose_a_wheel_on_a_row_and_a_wrong_row():
    w, fld = _watch()
    y0 = float(fld.row_y(w.row, 2.0))
    assert en.check(w, "follow", 2.0, y0 + 0.05, 0.0, 0.555, 0.6) is None
    kind, detail = en.check(w, "follow", 2.0, y0 + 0.23, 0.0, 0.555, 0.6)  # the left wheel over the row
    assert kind == "departure" and f"row {w.row}" in detail
    assert en.check(w, "follow", 2.0, y0 + 0.6, 0.0, 0.555, 0.6)[0] == "wrong_row"
    assert en.check(w, "turn", 7.0, y0, 0.0, 0.555, 0.6) is None  # in the headland: no crop under the wheels
    assert en.check(w, "turn", 10.0, y0, 0.0, 0.555, 0.6)[1].startswith("left the field")


def test_the_serpentine_alternates_sides_and_the_robot_is_put_back_a_metre_behind():
    w, fld = _watch()
    start = w.row
    assert w.side() == 1  # the first turn is to the left
    w.rows_done = 1
    w.next_row()
    assert (w.row, w.direction, w.side()) == (start + 1, -1, -1)
    w.rows_done = 2
    w.next_row()
    assert (w.row, w.direction) == (start + 2, 1)  # a serpentine crosses the field one row at a time
    first, last = w.ends[w.row]
    assert en.put_back_x(w, 1.5) == pytest.approx(0.5)
    assert en.put_back_x(w, last - 0.5) == pytest.approx(last - en.PUT_BACK_AHEAD)
    assert en.put_back_x(w, first + 0.2) == pytest.approx(first + en.ENTRY_INTO_ROW)


@pytest.mark.parametrize("period", [0.1, 1 / 30, 1 / 15])
def test_no_progress_after_ten_seconds_still_whatever_the_frame_period(period):
    still, t = en.Stillness(), 0.0
    first = None
    for _ in range(int(12 / period)):
        if still.add(t, 1.0, 2.0, 0.3) and first is None:
            first = t
        t += period
    assert first == pytest.approx(en.NO_PROGRESS_S, abs=period)
    still.clear()
    assert not any(still.add(k * period, 0.02 * k * period, 0.0, 0.0) for k in range(int(12 / period)))  # creeping


@pytest.mark.sim
@pytest.mark.slow
def test_an_endurance_run_of_one_short_field_in_this_process(tmp_path):
    dist = tmp_path / "short.yaml"
    dist.write_text("base: field\nrows_per_field: 2\nfield:\n  row_length: 3.0\n  curvature: [-0.01, 0.01]\n")
    s = en.run_endurance(0.001, str(dist), tmp_path / "out", seed=1, workers=1, camera={"rate": 10.0, "width": 320,
                                                                                       "height": 180})
    data = json.loads((tmp_path / "out" / "endurance.json").read_text())
    assert s["fields"] == 1 and data["fields"][0]["rows_done"] == 2, data["fields"][0]
    assert s["interventions"] == 0 and s["km"] > 0.006 and s["xte_rms_cm"] < 3.0, s
    assert "km per intervention" in (tmp_path / "out" / "endurance.md").read_text()


# Bounds of the agreement, from docs/results/fastloop/agreement.md (ten 5 m fields): what differs between the
# two is the graph's timing (a lockstep answer that comes late on a busy machine, mission states read from
# a topic), which moves stops by centimetres and the path by millimetres — one short pass by up to 1.7 cm
# RMS once on a machine loaded 6× over, so the cross-track error is compared over the two fields' passes;
# the graph's own runs of these fields span 1.16–3.76 cm pooled RMS and 2.8–10.0 cm maximum
# (docs/results/fastloop/graph_spread.md), so the bounds say "drives the rows like the graph", no closer
STOP_BOUND_M = 0.08
ENTRY_BOUND_CM = 2.5
XTE_RMS_BOUND_CM = 2.5
XTE_MAX_BOUND_CM = 6.0


@pytest.mark.graph
@pytest.mark.sim
@pytest.mark.slow
def test_the_fast_loop_agrees_with_the_dds_graph_on_two_fields(tmp_path):
    from croprow_bringup.fast_field import run_field_fast
    from croprow_bringup.field_experiment import run_field

    sets = ["field.row_length=3.0", "field.row_count=5", "camera.rate=10", "camera.width=320", "camera.height=180"]
    run_field(2, 2, tmp_path / "dds", "field", sets, seed=1, gif_trial=None, progress=False)
    run_field_fast(2, 2, tmp_path / "fast", "field", sets, seed=1, workers=1)
    dds = json.loads((tmp_path / "dds" / "trials.json").read_text())
    fast = json.loads((tmp_path / "fast" / "trials.json").read_text())
    for a, b in zip(dds, fast):
        assert a["rows_completed"] == b["rows_completed"] == 2, (a, b)
        assert a["departed"] == b["departed"] and [e["correct"] for e in a["entries"]] == \
            [e["correct"] for e in b["entries"]], (a, b)
        assert all(abs(x - y) <= STOP_BOUND_M for x, y in zip(a["row_end_stop_errors_m"], b["row_end_stop_errors_m"]))
        assert all(abs(x["lateral_cm"] - y["lateral_cm"]) <= ENTRY_BOUND_CM for x, y in zip(a["entries"], b["entries"]))

    def xte(trials):
        passes = [p for m in trials for p in m["passes"]]
        return (sum(p["xte_rms_cm"] ** 2 for p in passes) / len(passes)) ** 0.5, max(p["xte_max_cm"] for p in passes)

    (rms_a, max_a), (rms_b, max_b) = xte(dds), xte(fast)
    assert abs(rms_a - rms_b) <= XTE_RMS_BOUND_CM and abs(max_a - max_b) <= XTE_MAX_BOUND_CM, (xte(dds), xte(fast))


def _results(out):
    data = json.loads((out / "endurance.json").read_text())
    return [{k: v for k, v in f.items() if k not in ("wall_s", "cpu_s")} for f in data["fields"]]


@pytest.mark.sim
@pytest.mark.slow
def test_an_endurance_run_on_a_local_ray_cluster_of_two_workers_gives_the_same_fields(tmp_path):
    pytest.importorskip("ray")
    dist = tmp_path / "short.yaml"
    dist.write_text("base: field\nrows_per_field: 1\nfield:\n  row_length: 2.5\n  curvature: [-0.01, 0.01]\n"
                    "  row_spacing: [0.55, 0.7]\n")
    camera = {"rate": 10.0, "width": 320, "height": 180}
    en.run_endurance(1.0, str(dist), tmp_path / "here", seed=5, workers=1, camera=camera, max_fields=2)
    s = en.run_endurance(1.0, str(dist), tmp_path / "ray", seed=5, workers=2, camera=camera, cluster="local",
                         max_fields=2)
    assert s["fields"] == 2 and s["cluster"] == "local"
    assert _results(tmp_path / "here") == _results(tmp_path / "ray")
