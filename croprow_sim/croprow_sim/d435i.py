"""The D435i's other sensors, simulated: aligned depth (uint16 mm) and the IMU; pure numpy.

What realsense2_camera 4.x publishes with ``align_depth.enable:=true``, ``enable_gyro:=true``,
``enable_accel:=true``, ``unite_imu_method:=2``:

- ``/camera/camera/aligned_depth_to_color/image_raw``: ``16UC1``, millimetres along the colour
  camera's optical axis (z, not ray length), in the colour image's pixels and intrinsics, frame
  ``camera_color_optical_frame``; 0 = no return.
- ``/camera/camera/imu``: ``sensor_msgs/Imu`` in ``camera_imu_optical_frame`` (x right, y down,
  z forward, as the colour optical frame; the D435i's IMU-to-colour rotation is nominally identity).
  The accelerometer gives specific force: a camera at rest reads gravity's reaction, +9.81 m/s²
  pointing up, so a level camera reads about (0, −9.81, 0).

API: :func:`depth_image` turns a metric z-depth render (``scene.FieldRenderer.render_depth``) into
the driver's image; :class:`Imu` makes accelerometer/gyro samples for a camera pose and motion.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from croprow_msgs_py.config import setting

GRAVITY = 9.80665  # m/s²


@dataclass(frozen=True)
class DepthParams:
    """Aligned depth of a D435i: range limits, stereo noise and holes."""

    min_range_m: float = setting(0.28, "nearest return (m; D435i min-Z at 1280x720)", 0.0, 5.0)
    max_range_m: float = setting(6.0, "farther surfaces give no return (m)", 0.5, 65.0)
    baseline_m: float = setting(0.050, "stereo baseline (m; D435i: 50 mm)", 0.001, 1.0)
    stereo_width: int = setting(848, "stereo resolution's width the noise refers to (px)", 16, 4096)
    stereo_hfov_deg: float = setting(87.0, "stereo imagers' horizontal field of view (deg)", 10.0, 170.0)
    subpixel: float = setting(0.08, "RMS disparity error (px; Intel's typical 0.08)", 0.0, 2.0)
    speckle_holes: float = setting(0.01, "share of pixels without a return, scattered", 0.0, 1.0)
    blob_holes: float = setting(0.03, "share of the image without a return in smooth blobs (glare, no texture)",
                                0.0, 1.0)

    def __post_init__(self) -> None:
        if not 0 <= self.min_range_m < self.max_range_m:
            raise ValueError("depth range: 0 <= min_range_m < max_range_m")
        if not (0 <= self.speckle_holes <= 1 and 0 <= self.blob_holes <= 1):
            raise ValueError("depth holes: shares within 0..1")

    @property
    def stereo_fx(self) -> float:
        return (self.stereo_width / 2) / math.tan(math.radians(self.stereo_hfov_deg) / 2)


def depth_rms_m(z, p: DepthParams = DepthParams()) -> np.ndarray:
    """RMS depth error (m) at z-depth ``z`` (m): z² · subpixel / (fx · baseline), Intel's D400 model
    (Grunnet-Jepsen et al., "Tuning depth cameras for best performance", Intel RealSense white paper);
    with the defaults 3.6 mm at 1 m, 32 mm at 3 m."""
    z = np.asarray(z, dtype=np.float64)
    return z * z * p.subpixel / (p.stereo_fx * p.baseline_m)


def depth_image(z_m: np.ndarray, p: DepthParams = DepthParams(), rng: np.random.Generator | None = None) -> np.ndarray:
    """A metric z-depth image (m, H×W float) → the driver's aligned depth: uint16 mm, noise growing
    with z², 0 outside the range and in holes. The aligned image's left invalid band (the left imager
    is the depth reference) falls outside the colour camera's narrower view at field ranges, so none
    is drawn."""
    rng = rng if rng is not None else np.random.default_rng()
    z = np.asarray(z_m, dtype=np.float64)
    valid = np.isfinite(z) & (z >= p.min_range_m) & (z <= p.max_range_m)
    noisy = z + rng.standard_normal(z.shape) * depth_rms_m(np.where(valid, z, 0.0), p)
    if p.speckle_holes > 0:
        valid &= rng.random(z.shape) >= p.speckle_holes
    if p.blob_holes > 0:
        h, w = z.shape
        coarse = rng.standard_normal((max(2, h // 24), max(2, w // 24))).astype(np.float32)
        smooth = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
        valid &= smooth < np.quantile(smooth, 1.0 - p.blob_holes)
    mm = np.rint(noisy * 1000.0)
    valid &= (noisy >= p.min_range_m) & (noisy <= p.max_range_m) & (mm < 65535)
    return np.where(valid, mm, 0).astype(np.uint16)


@dataclass(frozen=True)
class ImuParams:
    """The D435i's BMI055 after Intel's IMU calibration: white noise per sample and constant biases
    (each axis's bias drawn once, normal with these standard deviations)."""

    accel_noise_mps2: float = setting(0.015, "accelerometer white noise per sample (m/s²; 150 µg/√Hz at 100 Hz)",
                                      0.0, 10.0)
    accel_bias_mps2: float = setting(0.02, "accelerometer bias per axis, std of the draw (m/s²; ~2 mg)", 0.0, 10.0)
    gyro_noise_rps: float = setting(0.0035, "gyro white noise per sample (rad/s; 0.014 °/s/√Hz at 100 Hz)",
                                    0.0, 10.0)
    gyro_bias_rps: float = setting(0.005, "gyro bias per axis, std of the draw (rad/s)", 0.0, 10.0)
    vibration_mps2_per_mps: float = setting(0.5, "accelerometer vibration while driving, std per m/s of speed",
                                            0.0, 100.0)
    vibration_rps_per_mps: float = setting(0.05, "gyro vibration while driving, std per m/s of speed", 0.0, 100.0)


class Imu:
    """Accelerometer and gyro samples of a camera; the biases are fixed by ``seed``."""

    def __init__(self, params: ImuParams = ImuParams(), seed: int = 0) -> None:
        self.p = params
        self.rng = np.random.default_rng(seed + 8101)
        self.accel_bias = self.rng.normal(0.0, params.accel_bias_mps2, 3)
        self.gyro_bias = self.rng.normal(0.0, params.gyro_bias_rps, 3)

    def sample(self, r_world_optical: np.ndarray, accel_world=(0.0, 0.0, 0.0), omega_world=(0.0, 0.0, 0.0),
               speed: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(accelerometer m/s², gyro rad/s) in the IMU optical frame for a camera whose axes are
        ``r_world_optical`` (columns: optical x, y, z in a z-up world), accelerating by ``accel_world``
        (m/s²) and turning at ``omega_world`` (rad/s) while the robot drives at ``speed`` (m/s)."""
        r = np.asarray(r_world_optical, dtype=np.float64)
        specific_force = np.asarray(accel_world, dtype=np.float64) + np.array([0.0, 0.0, GRAVITY])
        a_sd = math.hypot(self.p.accel_noise_mps2, self.p.vibration_mps2_per_mps * abs(speed))
        g_sd = math.hypot(self.p.gyro_noise_rps, self.p.vibration_rps_per_mps * abs(speed))
        accel = r.T @ specific_force + self.accel_bias + self.rng.normal(0.0, a_sd, 3)
        gyro = r.T @ np.asarray(omega_world, dtype=np.float64) + self.gyro_bias + self.rng.normal(0.0, g_sd, 3)
        return accel, gyro


def up_in_optical(pitch_deg: float, roll_deg: float) -> np.ndarray:
    """The unit 'up' vector in the optical frame of a camera pitched (negative = looking down) and
    rolled (about its optical axis, positive = clockwise seen from behind: its right side goes down)
    on a level robot; what a resting accelerometer reads, divided by g."""
    p, r = math.radians(pitch_deg), math.radians(roll_deg)
    return np.array([-math.sin(r) * math.cos(p), -math.cos(r) * math.cos(p), math.sin(p)])
