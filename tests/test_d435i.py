"""The simulated D435i depth and IMU: the pure sensor models, MuJoCo's depth render, the sim node's topics."""
import math

import numpy as np
import pytest
from sensor_msgs.msg import CameraInfo, Image, Imu

from croprow_bringup.session import GraphSession, node
from croprow_msgs_py import names, qos
from croprow_msgs_py.image_conv import image_to_numpy
from croprow_sim.d435i import GRAVITY, DepthParams, ImuParams, depth_image, depth_rms_m, up_in_optical
from croprow_sim.d435i import Imu as ImuModel
from croprow_sim.scenario import load_scenario
from croprow_sim.simulation import Simulation

pytestmark = [pytest.mark.unit]


def test_depth_noise_grows_with_the_square_of_range_and_range_limits_give_no_return():
    p = DepthParams(speckle_holes=0.0, blob_holes=0.0)
    rng = np.random.default_rng(3)
    errors = {}
    for z in (1.0, 2.0, 4.0):
        img = depth_image(np.full((200, 200), z), p, rng)
        errors[z] = float(np.std(img.astype(float) / 1000 - z))
        assert abs(float(np.mean(img)) / 1000 - z) < 0.01
        assert errors[z] == pytest.approx(max(float(depth_rms_m(z, p)), 0.0003), rel=0.25)
    assert errors[4.0] > 10 * errors[1.0]
    img = depth_image(np.array([[0.1, 7.0, np.inf, 1.5]]), p, rng)
    assert img.dtype == np.uint16 and list(img[0, :3]) == [0, 0, 0] and img[0, 3] > 0


def test_depth_holes_take_their_share():
    p = DepthParams(speckle_holes=0.02, blob_holes=0.05)
    img = depth_image(np.full((360, 640), 1.5), p, np.random.default_rng(1))
    assert 0.05 < float(np.mean(img == 0)) < 0.10


@pytest.mark.sim
def test_imu_at_rest_reads_gravity_up_in_the_optical_frame_and_vibrates_when_driving():
    imu = ImuModel(ImuParams(), seed=4)
    sim = Simulation(load_scenario(None, ["camera.pitch_deg=-30", "camera.roll_deg=2"]), render=False)
    r = sim.camera()[1]
    still = np.array([imu.sample(r)[0] for _ in range(400)])
    up = up_in_optical(-30, 2)
    assert np.allclose(still.mean(axis=0) / GRAVITY, up, atol=0.01)
    assert up[1] < -0.8 and up[2] < -0.45  # y down: up is -y; looking down: up is behind (-z)
    driving = np.array([imu.sample(r, speed=0.5)[0] for _ in range(400)])
    assert driving.std(axis=0).min() > 5 * still.std(axis=0).max()


@pytest.mark.sim
def test_rendered_depth_of_the_ground_matches_the_mount():
    sc = load_scenario(None, ["camera.pitch_deg=-20", "field.row_count=5", "depth.speckle_holes=0",
                              "depth.blob_holes=0"])
    sim = Simulation(sc)
    try:
        depth = sim.render_depth()
    finally:
        sim.close()
    cam = sc.camera
    assert depth.shape == (cam.height, cam.width) and depth.dtype == np.uint16
    # the bottom row's corners see bare soil: z from the mount's height and pitch
    v = cam.height - 1
    b = (v - (cam.height - 1) / 2) / cam.fy
    p = math.radians(cam.pitch_deg)
    z = cam.mount_height / (-math.sin(p) + b * math.cos(p))
    assert abs(float(depth[v, 5]) / 1000 - z) < 0.02 and abs(float(depth[v, -6]) / 1000 - z) < 0.02
    assert float(np.mean(depth[0] == 0)) > 0.9  # the top row looks past the depth range


@pytest.mark.graph
@pytest.mark.sim
def test_sim_node_publishes_aligned_depth_and_imu():
    sim = node("sim", ["-p", "depth_rate_hz:=2.0", "-p", "imu_rate_hz:=100.0", "-p", "lockstep:=false",
                       "-p", "scenario_set:=field.row_count=5"])
    with GraphSession([sim]) as session:
        probe = session.probe("croprow_test_d435i")
        depth = probe.record(Image, names.CAMERA_DEPTH, qos.CAMERA_SUB)
        info = probe.record(CameraInfo, names.CAMERA_DEPTH_INFO, qos.CAMERA_SUB)
        imu = probe.record(Imu, names.CAMERA_IMU, qos.RESULT)
        session.wait_until(lambda: len(depth) >= 2 and len(imu) >= 50 and info, 120, "depth and IMU messages")
        msg = depth[-1][1]
        assert msg.encoding == "16UC1" and msg.header.frame_id == names.CAMERA_OPTICAL_FRAME
        arr = image_to_numpy(msg)
        assert arr.shape == (360, 640) and 0.5 < float(np.mean(arr > 0)) < 1.0
        m = imu[-1][1]
        assert m.header.frame_id == names.CAMERA_IMU_FRAME and m.orientation_covariance[0] == -1.0
        a = np.array([m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z])
        assert np.allclose(a / GRAVITY, up_in_optical(-25, 0), atol=0.03)
        stamps = [s[1].header.stamp.sec + s[1].header.stamp.nanosec * 1e-9 for s in imu]
        assert np.median(np.diff(stamps)) == pytest.approx(0.01, abs=0.002)
