"""The simulation without ROS: field + robot + camera + renderer, stepped in fixed time."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .camera import camera_pose
from .d435i import Imu, depth_image
from .field import generate_field
from .labels import row_label_mask, tracking_errors
from .robot import DiffDrive, GroundDisturbance, RobotState
from .scenario import Scenario


@dataclass
class Truth:
    heading_error: float  # rad, > 0 when the robot points left of the row
    lateral: float  # m, > 0 when the robot is left of the row
    distance: float  # m travelled along the row


class Simulation:
    """Deterministic field simulation; ``render=False`` skips MuJoCo (for pure-kinematics tests)."""

    def __init__(self, scenario: Scenario, render: bool = True) -> None:
        self.scenario = scenario
        self.field = generate_field(scenario.field)
        self.cam = scenario.camera
        self.disturbance = GroundDisturbance(scenario.field.ground_roughness, scenario.field.seed)
        self.renderer = None  # created on first render(): a GL context belongs to the thread that made it
        self.can_render = render
        self.row = self.field.central_row
        self.imu = Imu(scenario.imu, seed=scenario.field.seed)
        self._depth_rng = np.random.default_rng(scenario.field.seed + 5309)
        self.reset()

    def reset(self, x: float = 0.0, lateral: float = 0.0, heading_deg: float = 0.0) -> None:
        """Put the robot at ``x`` on the central row, offset ``lateral`` m (left +), heading in degrees."""
        y = float(self.field.row_y(self.row, x)) + lateral
        yaw = self.field.row_heading(x) + math.radians(heading_deg)
        self.robot = DiffDrive(self.scenario.robot, RobotState(x, y, yaw))
        self.time = 0.0
        self.odometer = 0.0
        self.start = (x, y, yaw)
        self.accel_body = (0.0, 0.0)  # m/s² forward and left (the IMU's specific force)

    def command(self, v: float, w: float) -> bool:
        return self.robot.command(v, w)

    def step(self, dt: float, substeps: int = 4) -> None:
        v0 = self.robot.state.v
        for _ in range(substeps):
            s = self.robot.step(dt / substeps)
            self.odometer += abs(s.v) * dt / substeps
        self.time += dt
        self.accel_body = ((s.v - v0) / dt if dt > 0 else 0.0, s.v * s.w)

    def camera(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.robot.state
        pitch, roll = self.disturbance(self.odometer)
        return camera_pose(self.cam, s.x, s.y, s.yaw, pitch, roll)

    def _renderer(self):
        if self.renderer is None:
            if not self.can_render:
                raise RuntimeError("this Simulation was created with render=False")
            from .scene import FieldRenderer

            self.renderer = FieldRenderer(self.field, self.cam)
        return self.renderer

    def render(self) -> np.ndarray:
        """The camera view (call render, render_depth and close from one thread)."""
        s = self.robot.state
        return self._renderer().render(*self.camera(), robot_xy_yaw=(s.x, s.y, s.yaw))

    def render_depth(self) -> np.ndarray:
        """The D435i's depth aligned to the colour view: uint16 mm, 0 = no return (``d435i``)."""
        s = self.robot.state
        z = self._renderer().render_depth(*self.camera(), robot_xy_yaw=(s.x, s.y, s.yaw))
        return depth_image(z, self.scenario.depth, self._depth_rng)

    def imu_sample(self) -> tuple[np.ndarray, np.ndarray]:
        """One (accelerometer m/s², gyro rad/s) sample in the camera's IMU optical frame, now."""
        s = self.robot.state
        ax, ay = self.accel_body
        c, si = math.cos(s.yaw), math.sin(s.yaw)
        accel_world = (ax * c - ay * si, ax * si + ay * c, 0.0)
        return self.imu.sample(self.camera()[1], accel_world, (0.0, 0.0, s.w), s.v)

    def label(self) -> np.ndarray:
        return row_label_mask(self.field, self.cam, *self.camera())

    def truth(self) -> Truth:
        s = self.robot.state
        he, lat = tracking_errors(self.field, self.row, s.x, s.y, s.yaw)
        return Truth(he, lat, s.x - self.start[0])

    @property
    def row_ended(self) -> bool:
        """A servoing trial's row is done: the robot has driven ``row_length`` of rows that run on past
        it. Rows that really end (``row_extension`` 0) never end a run: the robot's mission does."""
        f = self.scenario.field
        return f.row_extension > 0 and self.robot.state.x >= f.row_length

    def rewind(self, distance: float) -> None:
        """Move the robot ``distance`` m back along its row, its offset and heading to the row kept: an
        endless row for soaks. The odometry frame moves with it (odometry's position goes on without a
        jump; on curved rows its heading turns by the rows' change of direction); time and the odometer
        go on."""
        s, f = self.robot.state, self.field
        x = s.x - distance
        _, lateral = tracking_errors(f, self.row, s.x, s.y, s.yaw)
        y = float(f.row_y(self.row, x)) + lateral / math.cos(f.row_heading(x))
        yaw = s.yaw + f.row_heading(x) - f.row_heading(s.x)
        self.start = (self.start[0] - distance, self.start[1] + y - s.y, self.start[2])
        s.x, s.y, s.yaw = x, y, yaw

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None
