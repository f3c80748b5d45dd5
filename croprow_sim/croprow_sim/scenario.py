"""Scenario files (YAML): field, camera and robot parameters, validated with the key named on error."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import yaml

from croprow_msgs_py.config import build, read_mapping
from croprow_msgs_py.errors import ConfigError

from .camera import CameraParams
from .d435i import DepthParams, ImuParams
from .field import FieldParams
from .robot import RobotParams

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
SECTIONS = {"field": FieldParams, "camera": CameraParams, "robot": RobotParams, "depth": DepthParams,
            "imu": ImuParams}


class ScenarioError(ConfigError):
    """A scenario file or override is invalid; the message names the key."""


@dataclass(frozen=True)
class Scenario:
    name: str = "default"
    field: FieldParams = dataclasses.field(default_factory=FieldParams)
    camera: CameraParams = dataclasses.field(default_factory=CameraParams)
    robot: RobotParams = dataclasses.field(default_factory=RobotParams)
    depth: DepthParams = dataclasses.field(default_factory=DepthParams)
    imu: ImuParams = dataclasses.field(default_factory=ImuParams)

    def to_dict(self) -> dict:
        return {"name": self.name, **{k: dataclasses.asdict(getattr(self, k)) for k in SECTIONS}}


def from_dict(data: dict, name: str = "scenario", where: str = "scenario") -> Scenario:
    """Build a Scenario from nested dicts; unknown sections/keys and bad values raise ScenarioError."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}: expected a mapping of sections ({', '.join(SECTIONS)})")
    unknown = set(data) - set(SECTIONS) - {"name"}
    if unknown:
        raise ScenarioError(f"{where}: unknown section(s) {', '.join(sorted(unknown))} "
                            f"(known: name, {', '.join(SECTIONS)})")
    parts = {}
    for sec, cls in SECTIONS.items():
        values = data.get(sec) or {}
        if not isinstance(values, dict):
            raise ScenarioError(f"{where}: section {sec} must be a mapping")
        try:
            parts[sec] = build(cls, values, where=where, key_prefix=f"{sec}.")
        except ConfigError as exc:
            raise ScenarioError(str(exc)) from None
    return Scenario(name=str(data.get("name", name)), **parts)


def load_scenario(path: str | Path | None = None, overrides: list[str] | None = None) -> Scenario:
    """Read a scenario YAML (None/'' = default.yaml; a bare name = a file in croprow_sim/scenarios)."""
    if not path:
        path = SCENARIO_DIR / "default.yaml"
    path, data = read_mapping(path, SCENARIO_DIR, "scenario file", "sections " + ", ".join(SECTIONS), ScenarioError)
    for item in overrides or []:
        key, sep, raw = item.partition("=")
        sec, dot, name = key.partition(".")
        if not sep or not dot:
            raise ScenarioError(f"override {item!r} must look like section.key=value")
        data.setdefault(sec, {})
        if not isinstance(data[sec], dict):
            raise ScenarioError(f"override {item!r}: {sec} is not a section")
        data[sec][name] = yaml.safe_load(raw)
    return from_dict(data, name=path.stem, where=str(path))
