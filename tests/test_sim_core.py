"""Simulator modules without ROS: field, scenario validation, camera geometry, robot, labels, render."""
import math

import numpy as np
import pytest

from croprow_sim.camera import CameraParams, camera_pose, project
from croprow_sim.field import FieldParams, generate_field
from croprow_sim.labels import row_label_mask, tracking_errors
from croprow_sim.robot import DiffDrive, RobotParams, RobotState
from croprow_sim.scenario import ScenarioError, from_dict, load_scenario
from croprow_sim.servo_metrics import TrialTrace, summarise_trials, trial_headings

pytestmark = [pytest.mark.unit]


def test_field_defaults_follow_table_4():
    f = generate_field(FieldParams(plant_jitter=0.0, row_extension=0.0))
    p = f.params
    assert (p.row_spacing, p.plant_spacing, p.plant_height, p.row_length, p.row_count) == (0.6, 0.16, 0.06, 6.0, 20)
    assert len(f.row_offsets) == 20 and np.allclose(np.diff(f.row_offsets), 0.6)
    crops = [pl for pl in f.plants if not pl.weed]
    assert len(crops) == 20 * (int(6.0 / 0.16) + 1)
    assert all(0.03 - 1e-9 <= pl.height <= 0.09 + 1e-9 for pl in crops)


def test_gaps_weeds_and_curvature():
    f = generate_field(FieldParams(gap_probability=0.1, weed_density=5, curvature=0.05, seed=3, row_extension=0.0))
    crops = [pl for pl in f.plants if not pl.weed]
    assert len(crops) < 20 * 38 * 0.8  # gaps removed plants
    assert sum(pl.weed for pl in f.plants) > 100
    assert f.row_y(f.central_row, 4.0) == pytest.approx(f.row_offsets[f.central_row] + 0.05 * 16 / 2)
    assert f.row_heading(4.0) == pytest.approx(math.atan(0.2))


def test_scenario_rejects_unknown_keys_and_bad_values(tmp_path):
    assert load_scenario().name == "default"
    assert load_scenario("hard").field.weed_density > 0
    bad = tmp_path / "bad.yaml"
    bad.write_text("field:\n  row_spacng: 0.5\n")
    with pytest.raises(ScenarioError, match="field.row_spacng"):
        load_scenario(bad)
    bad.write_text("field:\n  row_spacing: -0.5\n")
    with pytest.raises(ScenarioError, match="row_spacing must be > 0"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="unknown section"):
        from_dict({"feild": {}})
    with pytest.raises(ScenarioError, match="camera.rate"):
        from_dict({"camera": {"rate": "fast"}})
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "missing.yaml")
    assert load_scenario(None, ["field.row_spacing=0.5"]).field.row_spacing == 0.5


def test_camera_geometry_d435i():
    cam = CameraParams()
    assert cam.fx == pytest.approx(cam.fy, rel=0.02)  # 69° x 42° at 16:9 gives square pixels
    pos, r = camera_pose(cam, 0, 0, 0)
    assert pos[2] == pytest.approx(0.9)
    # the optical axis points 25° down
    assert r[:, 2] @ np.array([0, 0, -1.0]) == pytest.approx(math.sin(math.radians(25)))
    ground_ahead = np.array([[pos[0] + 0.9 / math.tan(math.radians(25)), 0, 0]])
    uv, z = project(cam, pos, r, ground_ahead)
    assert uv[0] == pytest.approx([(cam.width - 1) / 2, (cam.height - 1) / 2], abs=0.5)
    # a robot yawed left sees the row ahead to the right
    pos, r = camera_pose(cam, 0, 0, math.radians(10))
    uv, _ = project(cam, pos, r, np.array([[4.0, 0, 0]]))
    assert uv[0, 0] > cam.width / 2


def test_robot_limits_and_nan_commands():
    bot = DiffDrive(RobotParams(max_linear_accel=1.0), RobotState())
    assert not bot.command(float("nan"), 0.0) and not bot.command(0.1, float("inf"))
    assert bot.command(5.0, 0.0)
    bot.step(0.1)
    assert bot.state.v == pytest.approx(0.1)
    for _ in range(20):
        bot.step(0.1)
    assert bot.state.v == pytest.approx(1.0)  # clamped to max_linear
    bot = DiffDrive(state=RobotState(v=1.0, w=1.0))
    bot.command(1.0, 1.0)
    for _ in range(100):
        bot.step(math.pi / 100)  # half a circle of radius 1
    assert (bot.state.x, bot.state.y) == pytest.approx((0.0, 2.0), abs=1e-6)


def test_label_mask_and_tracking_errors():
    sc = load_scenario()
    f = generate_field(sc.field)
    pos, r = camera_pose(sc.camera, 1.0, float(f.row_y(f.central_row, 1.0)), 0.0)
    mask = row_label_mask(f, sc.camera, pos, r)
    bottom = np.nonzero(mask[-1])[0]
    assert bottom.size and abs(bottom.mean() - (sc.camera.width - 1) / 2) < 15  # central row at the bottom centre
    he, lat = tracking_errors(f, f.central_row, 1.0, f.row_y(f.central_row, 1.0) + 0.1, math.radians(5))
    assert he == pytest.approx(math.radians(5)) and lat == pytest.approx(0.1)


def test_servo_metrics():
    h = np.array([20, 12, 5, 1.5, -0.5, -1, 0.2])
    tr = TrialTrace(20.0, h, np.array([0, 0.01, 0.02, 0.03, 0.02, 0.01, 0.0]), np.ones(7, bool))
    m = tr.metrics()
    assert m["settling_frames"] == 3 and m["overshoot_deg"] == pytest.approx(1.0)
    assert m["mean_abs_dtheta_deg"] == pytest.approx(np.abs(h).mean()) and not m["departed"]
    s = summarise_trials([m, dict(m, departed=True, settling_frames=None)])
    assert s["departures"] == 1 and s["never_settled"] == 1 and s["mean_settling_frames"] == 3
    hs = trial_headings(20)
    assert len(hs) == 20 and sum(x > 0 for x in hs) == 10 and max(map(abs, hs)) == 20


@pytest.mark.sim
def test_render_matches_labels(tmp_path):
    from croprow_sim.simulation import Simulation

    sim = Simulation(load_scenario(None, ["field.row_count=7"]))
    sim.reset(1.0, 0.0, 0.0)
    rgb = sim.render()
    label = sim.label() > 0
    sim.close()
    assert rgb.shape == (360, 640, 3) and rgb.dtype == np.uint8
    green = (rgb[..., 1].astype(int) - rgb[..., 0] > 40)
    # plants sit on the labelled rows: far more green on the label lines than off them
    assert green[label].mean() > 4 * green[~label].mean()


def test_gif_writer(tmp_path):
    from croprow_bringup.experiment import write_gif

    frames = [np.full((36, 64, 3), i * 20, np.uint8) for i in range(9)]
    write_gif(tmp_path / "a.gif", frames, every=3, width=32)
    data = (tmp_path / "a.gif").read_bytes()
    assert data[:6] in (b"GIF87a", b"GIF89a") and len(data) > 100
