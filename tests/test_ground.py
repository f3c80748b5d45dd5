"""Ground geometry and the row curve against the simulator's known poses (no rendering, no ROS)."""
import math

import cv2
import numpy as np
import pytest

from croprow_perception.ground.curve import CurveParams, errors_at_robot, fit_ground_row
from croprow_perception.ground.ground import GroundCamera, MountParams
from croprow_perception.rowline.tsm import triangle_scan
from croprow_sim.camera import CameraParams, camera_pose, project
from croprow_sim.scenario import load_scenario
from croprow_sim.simulation import Simulation

pytestmark = [pytest.mark.unit]


def _camera(cam: CameraParams) -> GroundCamera:
    return GroundCamera.from_k(cam.width, cam.height, cam.K.ravel(),
                               MountParams(cam.mount_height, cam.pitch_deg, cam.mount_forward))


@pytest.mark.parametrize("pitch,height", [(-25.0, 0.9), (-32.0, 0.6), (-18.0, 1.1)])
def test_pixel_to_ground_within_1_cm_at_1_to_3_m(pitch, height):
    cam = CameraParams(pitch_deg=pitch, mount_height=height)
    g = _camera(cam)
    pos, r = camera_pose(cam, 0.0, 0.0, 0.0)  # robot at the origin: world = base_link
    xs, ys = np.meshgrid(np.linspace(1.0, 3.0, 9), np.linspace(-0.8, 0.8, 9))
    pts = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    uv, z = project(cam, pos, r, pts)
    inside = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
    assert inside.sum() > 20
    gx, gy = g.pixel_to_ground(uv[inside, 0], uv[inside, 1])
    assert np.abs(gx - pts[inside, 0]).max() < 0.01 and np.abs(gy - pts[inside, 1]).max() < 0.01
    u, v = g.ground_to_pixel(pts[inside, 0], pts[inside, 1])
    assert np.abs(u - uv[inside, 0]).max() < 0.01 and np.abs(v - uv[inside, 1]).max() < 0.01


def test_fov_and_scaled_cameras_agree_with_camera_info():
    cam = CameraParams()
    from_info = _camera(cam)
    from_fov = GroundCamera.from_fov(cam.width, cam.height)
    assert from_fov.row_ground(300)[0] == pytest.approx(from_info.row_ground(300)[0], rel=1e-6)
    small = from_info.scaled(256, 256)  # the network's squeezed mask
    x_small, _ = small.pixel_to_ground(128.0, 200.0)
    x_full, _ = from_info.pixel_to_ground((128.0 + 0.5) * 640 / 256 - 0.5, (200.0 + 0.5) * 360 / 256 - 0.5)
    assert x_small == pytest.approx(x_full, abs=1e-9)
    with pytest.raises(ValueError, match="pinhole"):
        GroundCamera.from_k(640, 360, [0.0] * 9)


def test_errors_at_robot_on_a_known_curve():
    # a row 0.1 m to the left, parallel: offset 0.1, heading 0
    assert errors_at_robot(0.1, 0.0, 0.0) == pytest.approx((0.1, 0.0, 0.0), abs=1e-9)
    # a straight row crossing at 10°, 0.2 m to the right at x = 0: perpendicular distance 0.2·cos 10°
    d, h, k = errors_at_robot(-0.2, math.tan(math.radians(10)), 0.0)
    assert d == pytest.approx(-0.2 * math.cos(math.radians(10)), abs=1e-6) and math.degrees(h) == pytest.approx(10)


# poses up to x = 3 m: the simulated rows are parabolas y = c·x²/2, whose curvature falls along the view
# (at x = 4 m, c = 0.05: 90 % of c 1.2 m ahead, 69 % 7 m ahead; heading then 0.52° off), which no
# constant-curvature model can match
FOLLOWING = [(0.0, 0.0, 0.0), (2.0, 0.10, 5.0), (1.0, 0.05, 3.0), (3.0, -0.03, -2.0), (3.0, -0.06, -4.0)]
TURNED = [(4.0, -0.08, -8.0), (3.0, 0.05, 12.0), (2.0, 0.0, -15.0)]


@pytest.mark.parametrize("curvature", [0.0, 0.02, 0.04, -0.05])
@pytest.mark.parametrize("poses,cm,deg", [(FOLLOWING, 1.0, 0.5), (TURNED, 1.5, 1.0)], ids=["following", "turned"])
@pytest.mark.sim
def test_ground_errors_match_the_simulator_truth(curvature, poses, cm, deg):
    """Offset and heading within 1 cm / 0.5° when following (|heading| ≤ 5°; 1.5 cm / 1° turned up to
    15°), curvature within 0.01 1/m, on label masks of known poses."""
    sim = Simulation(load_scenario("default", [f"field.curvature={curvature}"]), render=False)
    cam = _camera(sim.cam)
    for x, lateral, heading in poses:
        sim.reset(x, lateral, heading)
        mask = cv2.resize(sim.label().astype(np.float32) / 255, (256, 256), interpolation=cv2.INTER_AREA)
        line = triangle_scan(mask)
        row = fit_ground_row(mask, line.lx1, line.lx2, cam)
        truth = sim.truth()  # the robot's errors against the row: the row's are the opposite
        pose = f"c={curvature} pose {x, lateral, heading}"
        assert row.offset == pytest.approx(-truth.lateral, abs=cm / 100), pose
        assert math.degrees(row.heading) == pytest.approx(-math.degrees(truth.heading_error), abs=deg), pose
        assert row.curvature == pytest.approx(curvature, abs=0.01), pose
        assert row.confidence > 0.9, pose


@pytest.mark.parametrize("x,lateral,heading", [(5.0, 0.0, -20.0), (3.0, 0.05, 15.0)])
@pytest.mark.sim
def test_the_row_under_the_robot_wins_over_the_one_nearest_the_image_centre(x, lateral, heading):
    """At large headings the Triangle Scan picks the neighbour row that meets the image bottom
    nearest its centre; the curve follows the row nearest the robot centre."""
    sim = Simulation(load_scenario("default", ["field.curvature=0.02"]), render=False)
    sim.reset(x, lateral, heading)
    mask = cv2.resize(sim.label().astype(np.float32) / 255, (256, 256), interpolation=cv2.INTER_AREA)
    line = triangle_scan(mask)
    cam = _camera(sim.cam)
    chosen = fit_ground_row(mask, line.lx1, line.lx2, cam)
    tsm_row = fit_ground_row(mask, line.lx1, line.lx2, cam, CurveParams(nearest_row=False))
    assert chosen.offset == pytest.approx(-lateral, abs=0.02)
    assert abs(math.degrees(chosen.heading) + heading) < 1.0
    assert abs(tsm_row.offset) > 0.4, "the straight line's own row is the neighbour (else this test proves nothing)"


def test_a_row_too_short_to_fit_gives_no_curve():
    mask = np.zeros((256, 256), np.float32)
    mask[250:, 120:126] = 1.0
    assert fit_ground_row(mask, 123.0, 123.0, GroundCamera.from_fov(640, 360)) is None


def test_remembered_points_move_with_the_robot_and_age_out():
    from croprow_perception.ground.curve import RowMemory

    mem = RowMemory(travel=2.0)
    mem.add((0.0, 0.0, 0.0, 0.0), np.array([[1.5, 0.1], [2.0, 0.1], [5.0, 0.1]]))  # 5 m: too far to keep
    pts = mem.points_in((1.0, 0.0, math.pi / 2, 1.0))  # 1 m on, turned left 90°
    assert pts.shape == (2, 2)
    assert pts[0] == pytest.approx([0.1, -0.5]) and pts[1] == pytest.approx([0.1, -1.0])
    assert len(mem.points_in((1.0, 0.0, 0.0, 2.5))) == 0  # 2.5 m of travel later: forgotten


@pytest.mark.sim
def test_memory_bridges_a_gap_in_front_of_the_robot():
    """Row points seen from farther back keep the fit right when the near part of the row is missing."""
    from croprow_perception.ground.curve import RowMemory

    sim = Simulation(load_scenario("default", ["field.curvature=0.03"]), render=False)
    cam = _camera(sim.cam)
    mem = RowMemory(2.5)

    def frame(x, blank_below=None):
        sim.reset(x, 0.04, 2.0)
        mask = cv2.resize(sim.label().astype(np.float32) / 255, (256, 256), interpolation=cv2.INTER_AREA)
        if blank_below is not None:
            mask[blank_below:] = 0.0  # the row (and all) missing near the robot
        s = sim.robot.state
        return mask, (s.x, s.y, s.yaw, x)

    for x in (1.0, 1.4, 1.8):
        mask, pose = frame(x)
        line = triangle_scan(mask)
        mem.add(pose, fit_ground_row(mask, line.lx1, line.lx2, cam, remembered=mem.points_in(pose)).inliers)
    mask, pose = frame(2.2, blank_below=150)  # ground beyond ≈2 m only
    line = triangle_scan(mask)
    alone = fit_ground_row(mask, line.lx1, line.lx2, cam)
    helped = fit_ground_row(mask, line.lx1, line.lx2, cam, remembered=mem.points_in(pose))
    truth = -sim.truth().lateral
    assert abs(helped.offset - truth) < 0.01
    assert abs(helped.offset - truth) <= abs(alone.offset - truth) + 1e-3
    assert helped.near < 1.0 < alone.near  # the remembered points reach below the camera's view


def test_scan_window_follows_the_row_and_resets():
    from croprow_perception.rowline.tsm import RowLine, ScanWindow, TSMParams, WindowParams

    base = TSMParams()
    win = ScanWindow(WindowParams(enabled=True, half_width=0.1, reset_after=2))
    assert win.params_for(base) == base
    win.update(RowLine(100.0, 200.0, 256, 256, 0.9, False))
    p = win.params_for(base)
    assert p.begin == pytest.approx(200 / 255 - 0.1) and p.cease == pytest.approx(200 / 255 + 0.1)
    win.update(RowLine(10.0, 250.0, 256, 256, 0.9, False))  # at the right edge: the window stays inside
    assert win.params_for(base).cease == pytest.approx(1.0) and win.params_for(base).begin == pytest.approx(0.8)
    win.update(None)
    assert win.params_for(base) != base  # one miss is tolerated
    win.update(None)
    assert win.params_for(base) == base
