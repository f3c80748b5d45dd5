"""``croprow calibrate``: the mount recovered from rendered depth and the simulated IMU, its refusals, the
command on a bag and on live topics, and the parameter file taken by the perception node."""
import os
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message

from croprow_bringup.session import GraphSession, node
from croprow_msgs_py import names
from croprow_msgs_py.bags import BagWriter
from croprow_msgs_py.errors import CalibrationError, GroundNotVisibleError, RobotMovingError
from croprow_msgs_py.image_conv import numpy_to_image
from croprow_perception.ground.calibration import Intrinsics, attitude_from_up, calibrate
from croprow_sim.d435i import up_in_optical
from croprow_sim.node import camera_info, imu_message
from croprow_sim.scenario import load_scenario
from croprow_sim.simulation import Simulation

pytestmark = [pytest.mark.unit]

CROPROW = [sys.executable, "-m", "croprow_bringup.cli"]
IMU_DT = 0.01


def random_mounts(n: int, seed: int):
    """(height m, pitch deg, roll deg) drawn from the ranges a field robot's camera is mounted in."""
    rng = np.random.default_rng(seed)
    return [(float(rng.uniform(0.6, 1.2)), float(rng.uniform(-40, -15)), float(rng.uniform(-3, 3)))
            for _ in range(n)]


def mount_scenario(height, pitch, roll, seed=1, extra=()):
    return load_scenario(None, [f"camera.mount_height={height}", f"camera.pitch_deg={pitch}",
                                f"camera.roll_deg={roll}", f"field.seed={seed}", "field.row_count=9", *extra])


def sim_window(sim: Simulation, depth_frames=3, imu_samples=200, drive=None):
    """Rendered depth frames and IMU samples of a standing (or, with ``drive`` = (v, w), moving) robot."""
    if drive is not None:
        sim.command(*drive)
    accel, gyro, speeds = [], [], []
    for _ in range(imu_samples):
        if drive is not None:
            sim.step(IMU_DT, substeps=1)
        a, g = sim.imu_sample()
        accel.append(a)
        gyro.append(g)
        speeds.append(abs(sim.robot.state.v))
    depth = [sim.render_depth() for _ in range(depth_frames)]
    return depth, np.array(accel), np.array(gyro), speeds


def intrinsics(cam) -> Intrinsics:
    return Intrinsics.from_k(cam.width, cam.height, cam.K.ravel())


def test_attitude_from_up_inverts_the_mount_convention():
    for p, r in ((-25, 0), (-40, 3), (-15, -2.5)):
        a = attitude_from_up(up_in_optical(p, r))
        assert a.pitch_deg == pytest.approx(p, abs=1e-9) and a.roll_deg == pytest.approx(r, abs=1e-9)


@pytest.mark.parametrize("height, pitch, roll", random_mounts(6, seed=37))
@pytest.mark.sim
def test_recovers_the_mount_from_rendered_depth_and_the_imu(height, pitch, roll):
    sc = mount_scenario(height, pitch, roll, seed=int(height * 1000))
    sim = Simulation(sc)
    try:
        depth, accel, gyro, speeds = sim_window(sim)
    finally:
        sim.close()
    cal = calibrate(depth, intrinsics(sc.camera), accel, gyro, speeds)
    assert abs(cal.height_m - height) < 0.02
    assert abs(cal.imu.pitch_deg - pitch) < 0.5 and abs(cal.imu.roll_deg - roll) < 0.5
    assert abs(cal.ground.pitch_deg - pitch) < 0.5 and abs(cal.ground.roll_deg - roll) < 0.5


@pytest.mark.parametrize("drive, says", [((0.5, 0.0), "moved"), ((0.0, 0.5), "turned")])
@pytest.mark.sim
def test_refuses_a_moving_robot(drive, says):
    sc = mount_scenario(0.9, -25, 0)
    sim = Simulation(sc)
    try:
        depth, accel, gyro, speeds = sim_window(sim, depth_frames=1, drive=drive)
    finally:
        sim.close()
    with pytest.raises(RobotMovingError, match=says):
        calibrate(depth, intrinsics(sc.camera), accel, gyro)  # the IMU alone tells
    still_accel = np.tile(accel.mean(axis=0), (len(accel), 1))
    with pytest.raises(RobotMovingError, match="odometry"):
        calibrate(depth, intrinsics(sc.camera), still_accel, np.zeros_like(gyro), speeds=[0.0, 0.3])


@pytest.mark.sim
def test_refuses_when_the_camera_sees_no_ground():
    sc = mount_scenario(0.9, -25, 0, extra=["camera.pitch_deg=15"])  # looking above the horizon: sky
    sim = Simulation(sc)
    try:
        depth, accel, gyro, _ = sim_window(sim, depth_frames=2)
    finally:
        sim.close()
    with pytest.raises(GroundNotVisibleError, match="depth points"):
        calibrate(depth, intrinsics(sc.camera), accel, gyro)


@pytest.mark.sim
def test_refuses_scattered_depth_and_ground_that_is_not_level():
    sc = mount_scenario(0.9, -25, 0)
    intr = intrinsics(sc.camera)
    rng = np.random.default_rng(5)
    sim = Simulation(sc)
    try:
        depth, accel, gyro, _ = sim_window(sim, depth_frames=1)
    finally:
        sim.close()
    clutter = [rng.uniform(500, 3000, (sc.camera.height, sc.camera.width)).astype(np.uint16)]
    with pytest.raises(GroundNotVisibleError, match="no dominant ground plane"):
        calibrate(clutter, intr, accel, gyro)
    # the same depth with the IMU of a camera pitched 8° further down: the ground seen is a slope
    tilted = Simulation(mount_scenario(0.9, -33, 0), render=False)
    _, accel_tilted, gyro_tilted, _ = sim_window(tilted, depth_frames=0)
    with pytest.raises(GroundNotVisibleError, match="from level"):
        calibrate(depth, intr, accel_tilted, gyro_tilted)


def test_too_few_imu_samples_name_the_driver_settings():
    sc = mount_scenario(0.9, -25, 0)
    with pytest.raises(CalibrationError, match="unite_imu_method"):
        calibrate([], intrinsics(sc.camera), np.zeros((3, 3)), np.zeros((3, 3)))


def _stamp(t: float) -> Time:
    return Time(sec=int(t), nanosec=int(round((t - int(t)) * 1e9)))


def write_sensor_bag(path, sim: Simulation, seconds=2.0, depth_rate=2.0, drive=None, t0=1_700_000_000.0):
    """A bag as realsense2_camera and the base record it: aligned depth + camera_info, united IMU, odometry."""
    w = BagWriter(path, "mcap")
    p = sim.scenario.imu
    if drive is not None:
        sim.command(*drive)
    n = int(round(seconds / IMU_DT))
    every = int(round(1 / (depth_rate * IMU_DT)))
    for i in range(n):
        t = t0 + i * IMU_DT
        if drive is not None:
            sim.step(IMU_DT, substeps=1)
        stamp, ns = _stamp(t), int(t * 1e9)
        a, g = sim.imu_sample()
        w.write(names.CAMERA_IMU, "sensor_msgs/msg/Imu", ns,
                serialize_message(imu_message(a, g, stamp, p.accel_noise_mps2, p.gyro_noise_rps)))
        if i % every == 0:
            w.write(names.CAMERA_DEPTH, "sensor_msgs/msg/Image", ns, serialize_message(
                numpy_to_image(sim.render_depth(), "16UC1", stamp, names.CAMERA_OPTICAL_FRAME)))
            w.write(names.CAMERA_DEPTH_INFO, "sensor_msgs/msg/CameraInfo", ns,
                    serialize_message(camera_info(sim.cam, stamp)))
        if i % 5 == 0:
            odom = Odometry()
            odom.header.stamp = stamp
            odom.twist.twist.linear.x = sim.robot.state.v
            w.write(names.ODOM, "nav_msgs/msg/Odometry", ns, serialize_message(odom))
    return w.close()


def run(*args, timeout=300, env=None):
    return subprocess.run(CROPROW + [str(a) for a in args], capture_output=True, text=True, timeout=timeout,
                          env=env)


@pytest.mark.sim
def test_calibrate_a_bag_writes_the_parameter_file(tmp_path):
    sc = mount_scenario(1.05, -31.0, 1.2, seed=3)
    sim = Simulation(sc)
    try:
        bag = write_sensor_bag(tmp_path / "standing", sim)
    finally:
        sim.close()
    out = tmp_path / "camera.yaml"
    r = run("calibrate", "--bag", bag, "--out-file", out)
    assert r.returncode == 0, r.stderr
    params = yaml.safe_load(out.read_text())[names.PERCEPTION_NODE]["ros__parameters"]
    assert abs(params["camera.height_m"] - 1.05) < 0.02 and abs(params["camera.pitch_deg"] + 31.0) < 0.5
    assert "camera height" in r.stdout and "roll" in r.stdout and str(out) in r.stdout
    r = run("calibrate", "--bag", bag, "--out-file", out, "--pitch-from", "ground", "--duration", "1")
    assert r.returncode == 0, r.stderr
    assert abs(yaml.safe_load(out.read_text())[names.PERCEPTION_NODE]["ros__parameters"]["camera.pitch_deg"]
               + 31.0) < 0.5


@pytest.mark.sim
def test_calibrate_refuses_a_bag_of_a_moving_robot_in_one_line(tmp_path):
    sim = Simulation(mount_scenario(0.9, -25.0, 0.0))
    try:
        bag = write_sensor_bag(tmp_path / "driving", sim, seconds=1.0, drive=(0.4, 0.0))
    finally:
        sim.close()
    out = tmp_path / "camera.yaml"
    r = run("calibrate", "--bag", bag, "--out-file", out)
    assert r.returncode == 2 and not out.exists()
    assert r.stderr.strip().startswith("croprow: the robot moved") and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    r = run("calibrate", "--bag", tmp_path / "nothing", "--out-file", out)
    assert r.returncode == 2 and r.stderr.startswith("croprow: bag not found")


@pytest.mark.graph
@pytest.mark.sim
def test_calibrate_live_from_the_sim_node_and_the_perception_node_takes_the_file(tmp_path):
    sets = "camera.mount_height=0.75;camera.pitch_deg=-35;field.row_count=9"
    sim = node("sim", ["-p", "depth_rate_hz:=2.0", "-p", "imu_rate_hz:=100.0", "-p", "lockstep:=false",
                       "-p", f"scenario_set:={sets}"])
    out = tmp_path / "camera.yaml"
    with GraphSession([sim]) as session:
        env = dict(os.environ)
        r = run("calibrate", "--duration", "3", "--wait", "120", "--out-file", out, timeout=300, env=env)
        session.check()
    assert r.returncode == 0, r.stderr
    assert "calibrate: 1/3 s" in r.stderr  # progress while it listens
    params = yaml.safe_load(out.read_text())[names.PERCEPTION_NODE]["ros__parameters"]
    assert abs(params["camera.height_m"] - 0.75) < 0.02 and abs(params["camera.pitch_deg"] + 35.0) < 0.5

    from croprow_bringup.param_tool import param_get

    with GraphSession([node("perception", ["--params-file", str(out), "-p", "threads:=1"])]) as session:
        values = {}

        def loaded():
            try:
                values["h"] = param_get(names.PERCEPTION_NODE, "camera.height_m", timeout=2.0)
                values["p"] = param_get(names.PERCEPTION_NODE, "camera.pitch_deg", timeout=2.0)
                return True
            except Exception:
                time.sleep(0.5)
                return False
        session.wait_until(loaded, 120, "the perception node's parameters")
    assert values == {"h": params["camera.height_m"], "p": params["camera.pitch_deg"]}
