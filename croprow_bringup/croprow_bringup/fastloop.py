"""The closed loop in one process, without DDS: the simulator's rendered frames through the perception
node's per-frame code (``croprow_perception.rowline.stream.RowStream`` around the ``CropRowDetector``) and the
controller node's (``croprow_control.follower.LineFollower``: safety monitor, mission, law), frame by
frame, as fast as the machine allows; no ROS.

It steps what the DDS graph does in lockstep (``croprow experiment field``): the sim publishes a frame
and the odometry of its time, perception answers with the line of that frame (the pose of the frame's
stamp moves its remembered row points), the controller answers with a command at the same clock, and the
sim drives it for one camera period (3 × 2 sub-steps, as ``SimNode.advance``). The line goes over the
graph as float32 (``geometry_msgs/Point32``); it is rounded the same way here. What the graph has and
this loop has not: the controller's watchdog between frames (it repeats the last command, which the sim
holds anyway, and stops on a stale line or odometry, which lockstep never lets happen) and the race of a
late odometry message.

It lives in croprow_bringup, the package that may compose croprow_perception, croprow_control and
croprow_sim (tests/test_architecture.py).
"""
from __future__ import annotations

import dataclasses
import math
import struct
from dataclasses import dataclass

from croprow_control.follower import LineFollower
from croprow_control.law import ControlParams, SafetyParams, Stop, StopReason
from croprow_control.mission import MissionParams, Pose
from croprow_msgs_py.line import CropRowLine
from croprow_perception.detector import CropRowDetector, DetectorConfig
from croprow_perception.ground.ground import GroundCamera
from croprow_perception.rowline.stream import RowStream
from croprow_sim.field_metrics import Frame
from croprow_sim.scenario import Scenario
from croprow_sim.simulation import Simulation

TERMINAL_WAIT = 1.5  # s standing still in a stopped state that end a trial (as field_experiment)
SUBSTEPS = 3  # the sim node's advance(): 3 steps of 2 sub-steps per camera period
CAMERA_FRAME = "camera_color_optical_frame"
_FLOATS = [f.name for f in dataclasses.fields(CropRowLine) if f.type in ("float", float)]


def _f32(v: float) -> float:
    return struct.unpack("f", struct.pack("f", v))[0] if math.isfinite(v) else v


def as_sent(line: CropRowLine) -> CropRowLine:
    """The line as the controller decodes it from its message: float32 values (``line_msg``)."""
    values = {k: _f32(float(getattr(line, k))) for k in _FLOATS}
    values["curve_px"] = tuple((_f32(float(u)), _f32(float(v))) for u, v in line.curve_px)
    if not math.isfinite(values["row_end_m"]):
        values["row_end_confidence"] = 0.0
    return dataclasses.replace(line, **values)


def stamp_of(t: float) -> tuple[int, int]:
    """(sec, nanosec) of a sim time, as ``croprow_msgs_py.stamps.to_time`` makes them."""
    ns = int(round(t * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


@dataclass
class Step:
    """What one frame did."""

    frame: Frame  # the robot's true pose at the frame and the mission's state after its command
    line: CropRowLine
    v: float
    w: float
    stop: Stop | None  # the controller's stop after this frame (None: moving)


class FastLoop:
    """A detector (loaded once) and what a field trial needs; ``trial`` starts one."""

    def __init__(self, threads: int = 1, model_path: str | None = None,
                 control: ControlParams = ControlParams(), safety: SafetyParams = SafetyParams(rearm_after_s=0.0),
                 **detector_kwargs) -> None:
        # the node's defaults, one network thread (workers run beside each other) and no thread switching
        self.detector = CropRowDetector(DetectorConfig(model_path=model_path, device="cpu", threads=threads,
                                                       adaptive_threads=False, **detector_kwargs))
        self.control, self.safety = control, safety

    def trial(self, scenario: Scenario, start_x: float, mission: MissionParams,
              lateral: float = 0.0, heading_deg: float = 0.0) -> "Trial":
        return Trial(self, scenario, start_x, mission, lateral, heading_deg)


class Trial:
    """One field driven by the loop: the sim (its renderer belongs to the calling thread), a fresh
    perception stream and an armed controller."""

    def __init__(self, loop: FastLoop, scenario: Scenario, start_x: float, mission: MissionParams,
                 lateral: float = 0.0, heading_deg: float = 0.0) -> None:
        self.loop = loop
        self.sim = Simulation(scenario)
        self.sim.reset(start_x, lateral, heading_deg)
        cam = scenario.camera
        det = loop.detector
        det.camera = GroundCamera.from_k(cam.width, cam.height, [float(v) for v in cam.K.ravel()], det.mount)
        self.period = 1.0 / cam.rate
        self.stream = RowStream(det)
        self.mission_params = mission
        self._odo: tuple[float, float, float] | None = None  # perception's odometer: last odom x, y and sum
        self.arm(mission)

    def arm(self, mission: MissionParams | None = None) -> None:
        """Arm the controller afresh (a new mission: ``mission`` or the last one), as ``~/enable`` does."""
        self.mission_params = mission or self.mission_params
        self.follower = LineFollower(self.loop.control, self.loop.safety, self.mission_params)
        self.stop: Stop | None = Stop(StopReason.NO_LINE, "armed")
        self.sim.command(0.0, 0.0)

    @property
    def mission(self):
        return self.follower.mission

    def odom(self) -> tuple[float, float, float]:
        """The sim's odometry pose (its frame starts where the robot started): x, y, yaw."""
        s, start = self.sim.robot.state, self.sim.start
        return s.x - start[0], s.y - start[1], math.atan2(math.sin(s.yaw), math.cos(s.yaw))

    def step(self) -> Step:
        """One camera frame: render, perceive, control, then drive one camera period."""
        sim = self.sim
        sec, nsec = stamp_of(sim.time)
        now = sec + nsec * 1e-9
        ox, oy, oyaw = self.odom()
        if self._odo is None:
            self._odo = (ox, oy, 0.0)
        else:
            self._odo = (ox, oy, self._odo[2] + math.hypot(ox - self._odo[0], oy - self._odo[1]))
        rgb = self.last_rgb = sim.render()
        det = self.loop.detector
        x = det.prepare(rgb)
        _, line, _ = self.stream.step(x, (rgb.shape[1], rgb.shape[0]), (ox, oy, oyaw, self._odo[2]), sec, nsec,
                                      CAMERA_FRAME)
        line = as_sent(line)
        s = sim.robot.state
        stop, cmd = self.follower.step(now, line, Pose(ox, oy, oyaw, now))
        if stop is None and cmd.stop is not None:
            stop = cmd.stop
        if stop is not None:
            self.stop = stop
            self.follower.halt()
            v, w = 0.0, 0.0
        else:
            self.stop = None
            v, w = cmd.v, cmd.w
        m = self.follower.mission
        frame = Frame(sim.time, s.x, s.y, s.yaw, m.state.name.lower(), m.rows_done)
        sim.command(v, w)
        for _ in range(SUBSTEPS):
            sim.step(self.period / SUBSTEPS, substeps=2)
        return Step(frame, line, v, w, self.stop)

    def place(self, x: float, y: float, yaw: float) -> None:
        """Put the robot down at (x, y, yaw) in the field, at rest (a person carrying it: odometry follows,
        its frame stays)."""
        s = self.sim.robot.state
        s.x, s.y, s.yaw, s.v, s.w = x, y, yaw, 0.0, 0.0
        self.sim.robot.cmd = (0.0, 0.0)

    def close(self) -> None:
        self.sim.close()


def field_limit(scenario: Scenario, rows: int) -> int:
    """Frames after which a field trial is abandoned (as ``croprow experiment field``)."""
    return int((rows * (scenario.field.row_length / 0.3 + 25) + 20) * scenario.camera.rate)


def drive_field(loop: FastLoop, scenario: Scenario, rows: int, start_x: float = 0.3,
                at_row_end: str = "serpentine", on_step=None) -> list[Frame]:
    """A ``croprow experiment field`` trial in the fast loop: until the mission has stood stopped for
    ``TERMINAL_WAIT`` s, or the frame limit."""
    mission = MissionParams(at_row_end=at_row_end, rows=rows, headland_width_m=scenario.field.headland_width)
    trial = loop.trial(scenario, start_x, mission)
    frames: list[Frame] = []
    still_since = None
    try:
        for _ in range(field_limit(scenario, rows)):
            st = trial.step()
            frames.append(st.frame)
            if on_step is not None:
                on_step(trial, st)
            if st.stop is not None and abs(trial.sim.robot.state.v) < 1e-3:
                still_since = st.frame.t if still_since is None else still_since
                if st.frame.t - still_since >= TERMINAL_WAIT:
                    break
            else:
                still_since = None
    finally:
        trial.close()
    return frames


def mission_params(rows: int, headland_width: float, side: int = 1) -> MissionParams:
    """A serpentine of ``rows`` rows, its first turn to the left (``side`` +1) or right."""
    return MissionParams(at_row_end="serpentine", rows=rows, headland_width_m=headland_width,
                         first_turn="left" if side > 0 else "right")
