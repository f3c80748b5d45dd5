"""D435i-like colour camera on the robot: intrinsics, mounting, projection; pure numpy.

Optical frame (REP-103 camera convention): x right, y down, z forward.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from croprow_msgs_py.config import setting


@dataclass(frozen=True)
class CameraParams:
    width: int = setting(640, "published image width (px)")
    height: int = setting(360, "published image height (px)")
    hfov_deg: float = setting(69.0, "horizontal field of view (D435i colour: 69°)")
    vfov_deg: float = setting(42.0, "vertical field of view (D435i colour: 42°)")
    mount_height: float = setting(0.9, "camera height above the ground (m)")
    mount_forward: float = setting(0.35, "camera ahead of the robot centre (m)")
    pitch_deg: float = setting(-25.0, "camera pitch (negative = looking down)")
    roll_deg: float = setting(0.0, "camera roll about its optical axis (positive = clockwise seen from behind)")
    rate: float = setting(30.0, "frames per second")

    def __post_init__(self) -> None:
        if self.width < 16 or self.height < 16:
            raise ValueError(f"camera resolution {self.width}x{self.height} is too small")
        if not (10 < self.hfov_deg < 170 and 10 < self.vfov_deg < 170):
            raise ValueError("camera field of view must be within 10..170 degrees")
        if self.mount_height <= 0 or self.rate <= 0:
            raise ValueError("mount_height and rate must be > 0")

    @property
    def fx(self) -> float:
        return (self.width / 2) / math.tan(math.radians(self.hfov_deg) / 2)

    @property
    def fy(self) -> float:
        return (self.height / 2) / math.tan(math.radians(self.vfov_deg) / 2)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, (self.width - 1) / 2], [0, self.fy, (self.height - 1) / 2], [0, 0, 1.0]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


# optical axes (x right, y down, z forward) expressed in a body frame (x forward, y left, z up)
_BODY_FROM_OPTICAL = np.array([[0, 0, 1.0], [-1, 0, 0], [0, -1, 0]])


def camera_pose(cam: CameraParams, x: float, y: float, yaw: float, pitch: float = 0.0,
                roll: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(position, R world←optical) for a robot at (x, y, yaw) with body pitch/roll disturbances (rad)."""
    r_body = _rot_z(yaw) @ _rot_y(-pitch) @ _rot_x(roll)  # positive pitch = nose up
    pos = np.array([x, y, 0.0]) + r_body @ np.array([cam.mount_forward, 0.0, cam.mount_height])
    # pitch_deg < 0 tilts the camera down; roll turns it about its own (pitched) forward axis
    r_mount = _rot_y(-math.radians(cam.pitch_deg)) @ _rot_x(math.radians(cam.roll_deg))
    return pos, r_body @ r_mount @ _BODY_FROM_OPTICAL


def project(cam: CameraParams, pos: np.ndarray, r_wo: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points (N,3) → pixel coordinates (N,2) and depth along the optical axis (N,)."""
    pc = (points - pos) @ r_wo  # = R^T (p - t) for each row
    z = pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = cam.fx * pc[:, 0] / z + (cam.width - 1) / 2
        v = cam.fy * pc[:, 1] / z + (cam.height - 1) / 2
    return np.stack([u, v], axis=1), z
