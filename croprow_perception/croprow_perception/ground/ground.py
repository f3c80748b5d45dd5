"""Image pixels ↔ the ground plane in the robot frame (REP-103 ``base_link``: x forward, y left, z up).

Pure numpy. A pinhole camera (intrinsics from ``CameraInfo`` when the graph has it, else from the
field of view) on a mount: height above the ground, pitch (negative = looking down) and forward
offset from the robot centre. Defaults: the D435i on the Husky as in the simulator (0.9 m, −25°,
0.35 m ahead, 69°×42°).

With no roll, an image row is a line of constant ground x, and ground y is linear in the column:
``Y = (cx − u)·s(v)`` with ``s(v)`` metres per pixel at that row. The curve fit leans on that.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from croprow_msgs_py.config import setting


@dataclass(frozen=True)
class MountParams:
    """Where the camera sits on the robot (node parameters ``camera.*``)."""

    # earlier names of fields: a value given by one is refused, naming the field's name now
    RENAMED: ClassVar[dict[str, str]] = {"height": "height_m", "forward": "forward_m"}
    height_m: float = setting(0.9, "camera height above the ground (m)", 0.05, 5.0)
    pitch_deg: float = setting(-25.0, "camera pitch, negative = looking down (deg)", -89.0, 0.0)
    forward_m: float = setting(0.35, "camera ahead of the robot centre, base_link x (m)", -5.0, 5.0)
    hfov_deg: float = setting(69.0, "horizontal field of view when no CameraInfo arrives (deg)", 10.0, 170.0)
    vfov_deg: float = setting(42.0, "vertical field of view when no CameraInfo arrives (deg)", 10.0, 170.0)

    def __post_init__(self) -> None:
        if not (0 < self.height_m and -90 < self.pitch_deg < 0 and 10 < self.hfov_deg < 170
                and 10 < self.vfov_deg < 170):
            raise ValueError("camera mount: height_m > 0, pitch within -90..0 deg (looking down), "
                             "fields of view within 10..170 deg")


@dataclass(frozen=True)
class GroundCamera:
    """A pinhole camera of a given image size on a mount; maps pixels to ground points and back."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    mount: MountParams = MountParams()

    @classmethod
    def from_fov(cls, width: int, height: int, mount: MountParams = MountParams()) -> "GroundCamera":
        fx = (width / 2) / math.tan(math.radians(mount.hfov_deg) / 2)
        fy = (height / 2) / math.tan(math.radians(mount.vfov_deg) / 2)
        return cls(width, height, fx, fy, (width - 1) / 2, (height - 1) / 2, mount)

    @classmethod
    def from_k(cls, width: int, height: int, k, mount: MountParams = MountParams()) -> "GroundCamera":
        """From a CameraInfo ``k`` (row-major 3x3); ValueError when it is not a usable pinhole matrix."""
        k = [float(v) for v in k]
        if len(k) != 9 or not all(math.isfinite(v) for v in k) or k[0] <= 0 or k[4] <= 0:
            raise ValueError(f"camera matrix K {k} is not a usable pinhole matrix")
        return cls(width, height, k[0], k[4], k[2], k[5], mount)

    def scaled(self, width: int, height: int) -> "GroundCamera":
        """The same camera for the image resized to ``width`` × ``height`` (e.g. the network's mask)."""
        sx, sy = width / self.width, height / self.height
        return GroundCamera(width, height, self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5,
                            (self.cy + 0.5) * sy - 0.5, self.mount)

    def row_ground(self, v) -> tuple[np.ndarray, np.ndarray]:
        """For image rows ``v``: ground x (m ahead of base_link) and metres per pixel across the row;
        NaN for rows at or above the horizon."""
        p = math.radians(self.mount.pitch_deg)
        b = (np.asarray(v, dtype=np.float64) - self.cy) / self.fy  # optical y (down) per unit optical z
        # the ray (optical z = 1, y = b) in the unpitched body frame, then pitched (p < 0 looks down)
        forward = math.cos(p) + b * math.sin(p)
        down = -math.sin(p) + b * math.cos(p)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(down > 1e-9, self.mount.height_m / down, np.nan)  # ray length per unit optical z
        return self.mount.forward_m + t * forward, t / self.fx

    def pixel_to_ground(self, u, v) -> tuple[np.ndarray, np.ndarray]:
        """Pixels → ground (x forward, y left) in base_link; NaN above the horizon."""
        x, s = self.row_ground(v)
        return x, (self.cx - np.asarray(u, dtype=np.float64)) * s

    def ground_to_pixel(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Ground points in base_link → pixels (u right, v down); NaN behind the camera."""
        p = math.radians(self.mount.pitch_deg)
        dx = np.asarray(x, dtype=np.float64) - self.mount.forward_m
        dz = -self.mount.height_m
        # body → optical: z_opt = forward component along the pitched axis, y_opt = down component
        zc = dx * math.cos(p) + dz * math.sin(p)
        yc = dx * math.sin(p) - dz * math.cos(p)
        with np.errstate(divide="ignore", invalid="ignore"):
            zc = np.where(zc > 1e-6, zc, np.nan)
            u = self.cx - self.fx * np.asarray(y, dtype=np.float64) / zc
            v = self.cy + self.fy * yc / zc
        return u, v
