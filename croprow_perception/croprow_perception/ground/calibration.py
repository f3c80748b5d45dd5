"""The camera's mount from the camera itself: pitch and roll from gravity, height from the ground in depth.

Pure numpy. Input: a window of the D435i's IMU samples (``camera_imu_optical_frame``, x right, y down,
z forward; the accelerometer reads +g pointing up at rest) and aligned depth images (uint16 mm in the
colour camera's pixels, 0 = no return) with the colour intrinsics, taken while the robot stands on
level ground.

- Pitch and roll: the mean accelerometer vector is "up" in the optical frame;
  pitch = asin(up_z) (negative = looking down), roll = atan2(−up_x, −up_y) (positive = the camera
  turned clockwise seen from behind). The window is refused when the gyro or accelerometer vary
  (the robot moves or shakes) or the odometry says the robot drives.
- Height: depth pixels back-projected with the colour intrinsics, a plane found by RANSAC, refined
  by least squares on its inliers (weighted by the stereo noise, which grows with z²); the height is
  the camera's distance to that plane, and the plane's normal is a second measure of pitch and roll.
  Refused when too few pixels return, when no plane holds most of them, or when the plane is not
  level (its normal far from gravity).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from croprow_msgs_py.config import setting
from croprow_msgs_py.errors import CalibrationError, GroundNotVisibleError, RobotMovingError

from .ground import MountParams

GRAVITY = 9.80665  # m/s²


@dataclass(frozen=True)
class CalibrationParams:
    """When ``croprow calibrate`` trusts its window, and how it fits the ground."""

    max_turn_rps: float = setting(0.03, "refuse when the mean gyro rate exceeds this (rad/s; turning)", 0.0, 10.0)
    max_gyro_std_rps: float = setting(0.02, "refuse when the gyro's spread exceeds this (rad/s; shaking)", 0.0, 10.0)
    max_accel_std_mps2: float = setting(0.08, "refuse when the accelerometer's spread exceeds this (m/s²; driving "
                                              "vibrates it)", 0.0, 10.0)
    max_gravity_error_mps2: float = setting(0.5, "refuse when the mean acceleration's size is this far from g "
                                                 "(m/s²; accelerating, or not in m/s²)", 0.0, 10.0)
    max_speed_mps: float = setting(0.02, "refuse when the odometry's speed exceeds this (m/s)", 0.0, 10.0)
    min_imu_samples: int = setting(50, "IMU samples the window needs", 3, 1_000_000)
    min_depth_points: int = setting(2000, "depth points (after the stride) the plane fit needs", 10, 10_000_000)
    stride: int = setting(4, "use every STRIDE-th depth pixel in each direction", 1, 64)
    max_range_m: float = setting(3.5, "leave out depth beyond this (m; the noise grows with z²)", 0.3, 65.0)
    ransac_iterations: int = setting(300, "RANSAC plane hypotheses", 10, 100_000)
    depth_rms_1m_m: float = setting(0.0036, "the depth's RMS error at 1 m, growing with z² (m; Intel's model for "
                                            "the D435i: 3.6 mm)", 0.0, 1.0)
    inlier_sigmas: float = setting(3.0, "a point is on the plane within this many of its noise's σ", 0.5, 100.0)
    inlier_floor_m: float = setting(0.01, "… and always within this distance (m)", 0.0, 1.0)
    min_inlier_share: float = setting(0.5, "refuse when the plane holds less of the points than this", 0.0, 1.0)
    max_tilt_deg: float = setting(3.0, "refuse when the plane's normal is farther from gravity than this (deg)",
                                  0.0, 90.0)
    seed: int = setting(0, "RANSAC's random seed")


@dataclass(frozen=True)
class Attitude:
    pitch_deg: float  # negative = looking down
    roll_deg: float  # positive = clockwise seen from behind


def attitude_from_up(up) -> Attitude:
    """Pitch and roll of a camera from the 'up' direction in its optical frame (any length)."""
    u = np.asarray(up, dtype=np.float64)
    u = u / np.linalg.norm(u)
    return Attitude(math.degrees(math.asin(max(-1.0, min(1.0, u[2])))), math.degrees(math.atan2(-u[0], -u[1])))


@dataclass(frozen=True)
class ImuWindow:
    """What the IMU said over the window: 'up' and how still it was."""

    up: np.ndarray  # unit vector, optical frame
    attitude: Attitude
    samples: int
    accel_std_mps2: float  # the largest axis's standard deviation
    gyro_mean_rps: float  # size of the mean rate (turning; includes the gyro's bias)
    gyro_std_rps: float


def imu_attitude(accel, gyro, params: CalibrationParams = CalibrationParams(), speeds=None) -> ImuWindow:
    """Pitch and roll from the accelerometer mean; RobotMovingError when the window was not still."""
    a = np.asarray(accel, dtype=np.float64).reshape(-1, 3)
    g = np.asarray(gyro, dtype=np.float64).reshape(-1, 3)
    if len(a) < params.min_imu_samples:
        raise CalibrationError(f"{len(a)} IMU samples in the window, {params.min_imu_samples} needed: is the IMU on "
                               "(realsense2_camera enable_accel:=true enable_gyro:=true unite_imu_method:=2)?")
    if not (np.isfinite(a).all() and np.isfinite(g).all()):
        raise CalibrationError("the IMU samples contain NaN or infinite values")
    if speeds is not None and len(speeds):
        fastest = float(np.max(np.abs(np.asarray(speeds, dtype=np.float64))))
        if fastest > params.max_speed_mps:
            raise RobotMovingError(f"the robot moved: odometry speed up to {fastest:.3f} m/s "
                                   f"(limit {params.max_speed_mps:g}); stop it and calibrate again")
    gyro_mean = float(np.linalg.norm(g.mean(axis=0))) if len(g) else 0.0
    gyro_std = float(g.std(axis=0).max()) if len(g) > 1 else 0.0
    accel_std = float(a.std(axis=0).max())
    if gyro_mean > params.max_turn_rps:
        raise RobotMovingError(f"the robot turned: mean gyro rate {gyro_mean:.3f} rad/s "
                               f"(limit {params.max_turn_rps:g}); stop it and calibrate again")
    if gyro_std > params.max_gyro_std_rps or accel_std > params.max_accel_std_mps2:
        raise RobotMovingError(f"the robot moved or shook: gyro spread {gyro_std:.3f} rad/s "
                               f"(limit {params.max_gyro_std_rps:g}), accelerometer spread {accel_std:.3f} m/s² "
                               f"(limit {params.max_accel_std_mps2:g}); let it stand still and calibrate again")
    mean = a.mean(axis=0)
    size = float(np.linalg.norm(mean))
    if abs(size - GRAVITY) > params.max_gravity_error_mps2:
        raise RobotMovingError(f"the mean acceleration is {size:.2f} m/s², not gravity ({GRAVITY:.2f}): the robot "
                               "accelerated, or the IMU does not report m/s²")
    up = mean / size
    return ImuWindow(up, attitude_from_up(up), len(a), accel_std, gyro_mean, gyro_std)


@dataclass(frozen=True)
class Intrinsics:
    """The colour camera's pinhole (aligned depth shares it): CameraInfo ``k`` and the image size."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_k(cls, width: int, height: int, k) -> "Intrinsics":
        k = [float(v) for v in k]
        if len(k) != 9 or not all(math.isfinite(v) for v in k) or k[0] <= 0 or k[4] <= 0 or width <= 0 or height <= 0:
            raise CalibrationError(f"the depth's camera matrix K {k} ({width}x{height}) is not a usable pinhole")
        return cls(int(width), int(height), k[0], k[4], k[2], k[5])


def merge_depth(frames) -> np.ndarray:
    """Several aligned depth images (uint16 mm) → one, in metres: each pixel's median over the
    frames that returned there (NaN where none did)."""
    stack = np.stack([np.asarray(f) for f in frames]).astype(np.float64)
    stack[stack == 0] = np.nan
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN pixels are NaN, as meant
            return np.nanmedian(stack, axis=0) / 1000.0


def backproject(depth_m: np.ndarray, intr: Intrinsics, stride: int = 1, max_range_m: float = math.inf) -> np.ndarray:
    """Depth (m, H×W, NaN or 0 = none) → points (N, 3) in the optical frame, every ``stride``-th pixel."""
    if depth_m.shape != (intr.height, intr.width):
        raise CalibrationError(f"depth image {depth_m.shape[1]}x{depth_m.shape[0]} does not match its intrinsics' "
                               f"{intr.width}x{intr.height} (aligned depth has the colour image's size)")
    v, u = np.mgrid[0:intr.height:stride, 0:intr.width:stride]
    z = depth_m[::stride, ::stride]
    ok = np.isfinite(z) & (z > 0) & (z <= max_range_m)
    z, u, v = z[ok], u[ok], v[ok]
    return np.stack([(u - intr.cx) / intr.fx * z, (v - intr.cy) / intr.fy * z, z], axis=1)


@dataclass(frozen=True)
class Plane:
    """n·p = d with n the unit normal pointing from the ground to the camera (up), d < 0."""

    normal: np.ndarray
    d: float
    inlier_share: float
    points: int

    @property
    def height_m(self) -> float:
        return -self.d  # the camera (origin) is on the normal's side: its distance to the plane


def _plane_through(p: np.ndarray) -> tuple[np.ndarray, float] | None:
    n = np.cross(p[1] - p[0], p[2] - p[0])
    size = np.linalg.norm(n)
    if size < 1e-9:
        return None
    n = n / size
    return n, float(n @ p[0])


def _weighted_fit(points: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, float]:
    w = weights / weights.sum()
    c = w @ points
    q = points - c
    cov = (q * w[:, None]).T @ q
    n = np.linalg.eigh(cov)[1][:, 0]  # the direction of least spread
    return n, float(n @ c)


def _tolerance(points: np.ndarray, norm: np.ndarray, n: np.ndarray, params: CalibrationParams) -> np.ndarray:
    """Each point's inlier distance to the plane with normal ``n``: an error δz in depth moves the point
    along its ray p/z, i.e. by δz·|n·p|/z off the plane, with δz's RMS growing with z²."""
    sigma = params.depth_rms_1m_m * norm * np.abs(points @ n)  # rms(z)·|n·p|/z = k·z·|n·p|
    return np.maximum(params.inlier_floor_m, params.inlier_sigmas * sigma)


def fit_ground_plane(points: np.ndarray, params: CalibrationParams = CalibrationParams()) -> Plane:
    """RANSAC over point triples, then noise-weighted least squares on the inliers (twice, the
    second time with the refined plane's inliers); the normal points up (towards the camera)."""
    n_pts = len(points)
    if n_pts < params.min_depth_points:
        raise GroundNotVisibleError(f"{n_pts} depth points within {params.max_range_m:g} m, "
                                    f"{params.min_depth_points} needed: the camera sees no ground near enough "
                                    "(sky, a covered lens, or no depth stream: align_depth.enable:=true)")
    rng = np.random.default_rng(params.seed)
    z = points[:, 2]
    best, best_count = None, -1
    for _ in range(params.ransac_iterations):
        hyp = _plane_through(points[rng.choice(n_pts, 3, replace=False)])
        if hyp is None:
            continue
        n, d = hyp
        count = int(np.count_nonzero(np.abs(points @ n - d) < _tolerance(points, z, n, params)))
        if count > best_count:
            best, best_count = hyp, count
    if best is None:
        raise GroundNotVisibleError("the depth points lie on a line: no plane can be fitted")
    n, d = best
    for _ in range(3):
        tol = _tolerance(points, z, n, params)
        inliers = np.abs(points @ n - d) < tol
        if np.count_nonzero(inliers) < 3:
            break
        n, d = _weighted_fit(points[inliers], 1.0 / tol[inliers] ** 2)
    inliers = np.abs(points @ n - d) < _tolerance(points, z, n, params)
    if d > 0:  # orient the normal from the ground towards the camera at the origin
        n, d = -n, -d
    return Plane(n, d, float(np.count_nonzero(inliers)) / n_pts, n_pts)


@dataclass(frozen=True)
class Calibration:
    """The mount measured by the camera: what ``croprow calibrate`` prints and writes."""

    height_m: float  # camera above the ground plane
    imu: Attitude  # from gravity
    ground: Attitude  # from the ground plane's normal
    tilt_deg: float  # angle between the plane's normal and gravity
    plane: Plane
    window: ImuWindow
    depth_frames: int

    def attitude(self, source: str = "imu") -> Attitude:
        if source not in ("imu", "ground"):
            raise CalibrationError(f"pitch source {source!r}: imu or ground")
        return self.imu if source == "imu" else self.ground


def calibrate(depth_frames, intr: Intrinsics, accel, gyro, speeds=None,
              params: CalibrationParams = CalibrationParams()) -> Calibration:
    """The mount from a still window: IMU attitude, ground plane height, and their cross-check."""
    window = imu_attitude(accel, gyro, params, speeds)
    frames = [f for f in depth_frames]
    if not frames:
        raise GroundNotVisibleError("no depth images in the window: is the aligned depth on "
                                    "(realsense2_camera align_depth.enable:=true)?")
    depth = merge_depth(frames)
    points = backproject(depth, intr, params.stride, params.max_range_m)
    plane = fit_ground_plane(points, params)
    if plane.inlier_share < params.min_inlier_share:
        raise GroundNotVisibleError(f"no dominant ground plane: the best plane holds {plane.inlier_share:.0%} of the "
                                    f"depth points (at least {params.min_inlier_share:.0%} needed); point the camera "
                                    "at open, level ground")
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, float(plane.normal @ window.up)))))
    if tilt > params.max_tilt_deg:
        raise GroundNotVisibleError(f"the plane the depth sees is {tilt:.1f}° from level (limit "
                                    f"{params.max_tilt_deg:g}°): a slope, a wall or a ridge, not the field's "
                                    "ground; stand the robot on level ground")
    return Calibration(plane.height_m, window.attitude, attitude_from_up(plane.normal), tilt, plane, window,
                       len(frames))


def mount_params(cal: Calibration, source: str = "imu", base: MountParams = MountParams()) -> MountParams:
    """The perception's mount with the measured height and pitch (the rest from ``base``);
    CalibrationError when the ground geometry cannot take them (a camera not looking down)."""
    import dataclasses

    try:
        return dataclasses.replace(base, height_m=round(cal.height_m, 4),
                                   pitch_deg=round(cal.attitude(source).pitch_deg, 3))
    except ValueError as exc:
        raise CalibrationError(f"the measured mount cannot be used: {exc}") from None


def report(cal: Calibration, source: str = "imu") -> str:
    """The result as a user reads it."""
    att = cal.attitude(source)
    w, g = cal.window, cal.ground
    return "\n".join([
        f"camera height   {cal.height_m:.3f} m (ground plane: {cal.plane.inlier_share:.0%} of "
        f"{cal.plane.points} depth points from {cal.depth_frames} frames)",
        f"camera pitch    {att.pitch_deg:.2f}° ({source}; imu {cal.imu.pitch_deg:.2f}°, ground {g.pitch_deg:.2f}°)",
        f"camera roll     {att.roll_deg:.2f}° ({source}; imu {cal.imu.roll_deg:.2f}°, ground {g.roll_deg:.2f}°)",
        f"ground vs gravity {cal.tilt_deg:.2f}°; IMU: {w.samples} samples, accelerometer spread "
        f"{w.accel_std_mps2:.3f} m/s², gyro {w.gyro_mean_rps:.4f} rad/s"])


ROLL_WARNING_DEG = 1.0  # the ground geometry assumes no roll; beyond this it bends the rows it sees


def params_yaml(cal: Calibration, node_name: str, source: str = "imu", command: str = "croprow calibrate") -> str:
    """The ROS 2 parameter file (``--params-file``) with the measured ``camera.*`` parameters."""
    att = cal.attitude(source)
    mount = mount_params(cal, source)
    lines = [f"# {command}: camera height from the ground plane in the aligned depth, pitch from {source}",
             f"# roll {att.roll_deg:.2f} deg (not a parameter: the ground geometry assumes none"
             + (f"; level the camera, it is over {ROLL_WARNING_DEG:g} deg" if abs(att.roll_deg) > ROLL_WARNING_DEG
                else "") + ")",
             f"# imu pitch {cal.imu.pitch_deg:.2f} roll {cal.imu.roll_deg:.2f}; ground pitch "
             f"{cal.ground.pitch_deg:.2f} roll {cal.ground.roll_deg:.2f}; ground vs gravity {cal.tilt_deg:.2f} deg",
             f"{node_name}:",
             "  ros__parameters:",
             f"    camera.height_m: {mount.height_m}",
             f"    camera.pitch_deg: {mount.pitch_deg}"]
    return "\n".join(lines) + "\n"
