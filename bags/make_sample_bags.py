"""Regenerate the sample bags of this folder (see README.md).

    python bags/make_sample_bags.py field   # needs ../shared/data/crdld_v1 (CRDLD test images)
    python bags/make_sample_bags.py sim     # runs the simulated graph for a few seconds and records it
    python bags/make_sample_bags.py husky   # a D435i on a Husky as `ros2 bag record` keeps it (simulated)
"""
from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def field_bag(out: Path = HERE / "crdld_field", n: int = 48, rate: float = 15.0) -> None:
    """CRDLD test frames, un-squeezed to 640x360, as JPEG CompressedImage + CameraInfo at ``rate`` Hz."""
    import cv2
    from builtin_interfaces.msg import Time
    from rclpy.serialization import serialize_message

    from croprow_msgs_py import names
    from croprow_msgs_py.bags import BagWriter
    from croprow_msgs_py.image_conv import rgb_to_compressed
    from croprow_sim.camera import CameraParams
    from croprow_sim.node import camera_info

    src = ROOT.parent / "shared" / "data" / "crdld_v1" / "test" / "image"
    if not src.is_dir():
        raise SystemExit(f"{src} not found: the field bag is made from CRDLD test images")
    if out.exists():
        shutil.rmtree(out)
    writer = BagWriter(out, "mcap")
    cam = CameraParams()
    t0 = 1_690_000_000 * 10**9  # a plausible July 2023 recording time
    for i in range(n):
        bgr = cv2.imread(str(src / f"{i * 5}.jpg"))  # every 5th frame: a spread of field conditions
        rgb = cv2.cvtColor(cv2.resize(bgr, (640, 360), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)
        t = t0 + int(i * 1e9 / rate)
        stamp = Time(sec=t // 10**9, nanosec=t % 10**9)
        msg = rgb_to_compressed(rgb, "jpeg", 85, stamp, names.CAMERA_OPTICAL_FRAME)
        writer.write(names.CAMERA_COMPRESSED, "sensor_msgs/msg/CompressedImage", t, serialize_message(msg))
        writer.write(names.CAMERA_INFO, "sensor_msgs/msg/CameraInfo", t, serialize_message(camera_info(cam, stamp)))
    writer.close()
    print(f"wrote {out}")


def sim_bag(out: Path = HERE / "sim_run", seconds: float = 10.0) -> None:
    """The simulated graph (sim + perception + controller) recorded for ``seconds`` of wall time."""
    import os

    from croprow_bringup.bag_tools import record
    from croprow_bringup.dds import graph_environment
    from croprow_bringup.launcher import Graph, NodeSpec
    from croprow_msgs_py import names

    env = graph_environment("loopback", 97)
    os.environ.update(env)
    if out.exists():
        shutil.rmtree(out)
    sim_time = ["-p", "use_sim_time:=true"]
    graph = Graph([
        NodeSpec("sim", "croprow_sim.node", ros_args=["-p", "publish_compressed:=true", "-p", "start_heading_deg:=8.0",
                                                       "-p", "scenario_set:=field.row_count=11"]),
        NodeSpec("perception", "croprow_perception.ros.node", ros_args=sim_time),
        NodeSpec("controller", "croprow_control.node", ros_args=sim_time + ["-p", "armed_on_start:=true",
                                                                               "-p", "rearm_after_s:=0.0"]),
    ], env)
    graph.start()
    try:
        time.sleep(8.0)  # nodes start; the sim waits in lockstep for the first answers
        topics = [names.CAMERA_COMPRESSED, names.CAMERA_INFO, names.ODOM, names.CMD_VEL, names.SIM_TRUTH,
                  names.LINE, names.CLOCK]
        record(out, topics, "mcap", duration=seconds)
    finally:
        graph.stop()
    print(f"wrote {out}")


# realsense2_camera 4.x defaults (camera_namespace/camera_name camera/camera, align_depth.enable, enable_infra1/2,
# unite_imu_method 2) and a Clearpath Jazzy Husky A200 with namespace a200_0000
HUSKY_NS = "/a200_0000"
HUSKY_TOPICS = {
    "color": "/camera/camera/color/image_raw",
    "color_compressed": "/camera/camera/color/image_raw/compressed",
    "color_info": "/camera/camera/color/camera_info",
    "depth": "/camera/camera/aligned_depth_to_color/image_raw",
    "depth_info": "/camera/camera/aligned_depth_to_color/camera_info",
    "infra1": "/camera/camera/infra1/image_rect_raw",
    "infra1_info": "/camera/camera/infra1/camera_info",
    "infra2": "/camera/camera/infra2/image_rect_raw",
    "infra2_info": "/camera/camera/infra2/camera_info",
    "imu": "/camera/camera/imu",
    "tf": "/tf",
    "tf_static": "/tf_static",
    "odom": HUSKY_NS + "/platform/odom",
    "odom_filtered": HUSKY_NS + "/platform/odom/filtered",
    "cmd_vel": HUSKY_NS + "/cmd_vel",
}
# receive time - header stamp: what a recording on the robot's computer shows (USB frames, DDS hops)
HUSKY_LATENCY_NS = {"camera": 30_000_000, "imu": 2_000_000, "platform": 4_000_000}


def _quat(r) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix."""
    import mujoco
    import numpy as np

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(r, dtype=np.float64).ravel())
    return float(q[1]), float(q[2]), float(q[3]), float(q[0])


def husky_bag(out: Path = HERE / "husky_d435i", seconds: float = 2.0, rate: float = 6.0, width: int = 320,
              height: int = 180, imu_rate: float = 200.0, odom_rate: float = 50.0, storage: str = "mcap",
              compression: str = "zstd") -> None:
    """The simulator driving a row, recorded as a D435i on a Husky records it: colour raw and JPEG,
    aligned depth (croprow_sim.d435i), infra1/2 (the colour frame in mono8: the simulator has no
    stereo imagers), every camera_info, the united IMU, /tf (odom → base_link) and /tf_static (the
    camera mount), the platform's and the EKF's odometry and the commands driving it. D435i profile
    320x180 at 6 Hz for 2 s keeps the bag small (2.3 MB);
    bag time = header stamp + a plausible latency per sensor.

        python bags/make_sample_bags.py husky
    """
    import math

    import cv2
    import numpy as np
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from rosbags.typesys import Stores, get_typestore

    from croprow_msgs_py import names
    from croprow_msgs_py.bags import BagWriter
    from croprow_msgs_py.image_conv import numpy_to_image, rgb_to_compressed
    from croprow_sim.camera import _BODY_FROM_OPTICAL, _rot_x, _rot_y
    from croprow_sim.node import camera_info, imu_message
    from croprow_sim.scenario import load_scenario
    from croprow_sim.simulation import Simulation

    T = HUSKY_TOPICS
    store = get_typestore(Stores.ROS2_JAZZY)  # TFMessage: tf2_msgs has no PyPI wheel, rosbags knows it
    sc = load_scenario("default", [f"camera.width={width}", f"camera.height={height}", f"camera.rate={rate}"])
    sim = Simulation(sc)
    sim.reset(x=1.0, lateral=0.03, heading_deg=4.0)
    cam = sc.camera
    t0 = 1_750_000_000 * 10**9  # a plausible June 2025 recording time
    if out.exists():
        shutil.rmtree(out)
    w = BagWriter(out, storage, compression)

    def _ns_stamp(ns: int):
        from builtin_interfaces.msg import Time

        return Time(sec=ns // 10**9, nanosec=ns % 10**9)

    def put(topic: str, msgtype: str, t_s: float, latency: str, msg) -> None:
        data = msg if isinstance(msg, (bytes, bytearray)) else serialize_message(msg)
        w.write(topic, msgtype, t0 + round(t_s * 1e9) + HUSKY_LATENCY_NS[latency], data)

    def transform(parent: str, child: str, stamp, xyz, quat):
        H, TS, Tr = (store.types[f"{m}"] for m in ("std_msgs/msg/Header", "geometry_msgs/msg/TransformStamped",
                                                   "geometry_msgs/msg/Transform"))
        V, Q = store.types["geometry_msgs/msg/Vector3"], store.types["geometry_msgs/msg/Quaternion"]
        S = store.types["builtin_interfaces/msg/Time"]
        return TS(header=H(stamp=S(sec=stamp.sec, nanosec=stamp.nanosec), frame_id=parent), child_frame_id=child,
                  transform=Tr(translation=V(*map(float, xyz)), rotation=Q(*quat)))

    def tf_message(transforms) -> bytes:
        msg = store.types["tf2_msgs/msg/TFMessage"](transforms=transforms)
        return bytes(store.serialize_cdr(msg, "tf2_msgs/msg/TFMessage"))

    # /tf_static once at the start, as robot_state_publisher and the camera driver latch it
    st = _ns_stamp(t0)
    r_mount = _rot_y(-math.radians(cam.pitch_deg)) @ _rot_x(math.radians(cam.roll_deg))
    static = [transform(names.BASE_FRAME, "camera_link", st, (cam.mount_forward, 0.0, cam.mount_height),
                        _quat(r_mount)),
              transform("camera_link", names.CAMERA_OPTICAL_FRAME, st, (0, 0, 0), _quat(_BODY_FROM_OPTICAL)),
              transform("camera_link", names.CAMERA_IMU_FRAME, st, (0, 0, 0), _quat(_BODY_FROM_OPTICAL))]
    put(T["tf_static"], "tf2_msgs/msg/TFMessage", 0.0, "platform", tf_message(static))

    tick = 1.0 / 600.0  # every sensor's period is a whole number of ticks
    every = {"imu": round(1 / imu_rate / tick), "odom": round(1 / odom_rate / tick), "frame": round(1 / rate / tick),
             "cmd": round(0.05 / tick)}
    x0, y0, _ = sim.start
    frames = 0
    for k in range(int(round(seconds / tick))):
        t = k * tick
        stamp = _ns_stamp(t0 + round(t * 1e9))
        s = sim.robot.state
        if k % every["cmd"] == 0:  # a plain P law on the simulator's truth: a drive along the row
            truth = sim.truth()
            v, wz = 0.5, float(np.clip(-1.2 * truth.heading_error - 2.0 * truth.lateral, -0.5, 0.5))
            sim.command(v, wz)
            cmd = TwistStamped()
            cmd.header.stamp, cmd.header.frame_id = stamp, names.BASE_FRAME
            cmd.twist.linear.x, cmd.twist.angular.z = v, wz
            put(T["cmd_vel"], "geometry_msgs/msg/TwistStamped", t, "platform", cmd)
        if k % every["imu"] == 0:
            accel, gyro = sim.imu_sample()
            put(T["imu"], "sensor_msgs/msg/Imu", t, "imu",
                imu_message(accel, gyro, stamp, sc.imu.accel_noise_mps2, sc.imu.gyro_noise_rps))
        if k % every["odom"] == 0:
            odom = Odometry()
            odom.header.stamp, odom.header.frame_id, odom.child_frame_id = stamp, names.ODOM_FRAME, names.BASE_FRAME
            odom.pose.pose.position.x, odom.pose.pose.position.y = s.x - x0, s.y - y0
            odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = math.sin(s.yaw / 2), math.cos(s.yaw / 2)
            odom.twist.twist.linear.x, odom.twist.twist.angular.z = s.v, s.w
            put(T["odom"], "nav_msgs/msg/Odometry", t, "platform", odom)
            put(T["odom_filtered"], "nav_msgs/msg/Odometry", t, "platform", odom)
            put(T["tf"], "tf2_msgs/msg/TFMessage", t, "platform", tf_message([transform(
                names.ODOM_FRAME, names.BASE_FRAME, stamp, (s.x - x0, s.y - y0, 0.0),
                (0.0, 0.0, math.sin(s.yaw / 2), math.cos(s.yaw / 2)))]))
        if k % every["frame"] == 0:
            rgb = sim.render()
            info = camera_info(cam, stamp)
            put(T["color"], "sensor_msgs/msg/Image", t, "camera", numpy_to_image(rgb, "rgb8", stamp,
                                                                                names.CAMERA_OPTICAL_FRAME))
            put(T["color_compressed"], "sensor_msgs/msg/CompressedImage", t, "camera",
                rgb_to_compressed(rgb, "jpeg", 85, stamp, names.CAMERA_OPTICAL_FRAME))
            put(T["color_info"], "sensor_msgs/msg/CameraInfo", t, "camera", info)
            put(T["depth"], "sensor_msgs/msg/Image", t, "camera",
                numpy_to_image(sim.render_depth(), "16UC1", stamp, names.CAMERA_OPTICAL_FRAME))
            put(T["depth_info"], "sensor_msgs/msg/CameraInfo", t, "camera", info)
            mono = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
            for side in ("infra1", "infra2"):
                frame = f"camera_{side}_optical_frame"
                put(T[side], "sensor_msgs/msg/Image", t, "camera", numpy_to_image(mono, "mono8", stamp, frame))
                info.header.frame_id = frame
                put(T[f"{side}_info"], "sensor_msgs/msg/CameraInfo", t, "camera", info)
            frames += 1
        sim.step(tick, substeps=1)
    sim.close()
    w.close()
    size = sum(f.stat().st_size for f in out.iterdir())
    print(f"wrote {out}: {frames} frames, {w.count} messages, {size / 1e6:.2f} MB")


if __name__ == "__main__":
    what = sys.argv[1:] or ["field", "sim"]
    for w in what:
        {"field": field_bag, "sim": sim_bag, "husky": husky_bag}[w]()
