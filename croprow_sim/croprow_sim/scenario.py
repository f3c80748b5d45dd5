"""Scenario files (YAML): field, camera and robot parameters, validated with the key named on error."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import yaml

from .camera import CameraParams
from .field import FieldParams
from .robot import RobotParams

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
SECTIONS = {"field": FieldParams, "camera": CameraParams, "robot": RobotParams}


class ScenarioError(ValueError):
    """A scenario file or override is invalid; the message names the key."""


@dataclass(frozen=True)
class Scenario:
    name: str = "default"
    field: FieldParams = dataclasses.field(default_factory=FieldParams)
    camera: CameraParams = dataclasses.field(default_factory=CameraParams)
    robot: RobotParams = dataclasses.field(default_factory=RobotParams)

    def to_dict(self) -> dict:
        return {"name": self.name, **{k: dataclasses.asdict(getattr(self, k)) for k in SECTIONS}}


def _coerce(cls, key: str, value, where: str):
    fdef = {f.name: f for f in dataclasses.fields(cls)}[key]
    default = fdef.default
    try:
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise TypeError("expected true/false")
            return value
        if isinstance(default, int):
            if isinstance(value, bool) or int(value) != value:
                raise TypeError("expected an integer")
            return int(value)
        if isinstance(default, float):
            if isinstance(value, bool):
                raise TypeError("expected a number")
            return float(value)
        if isinstance(default, tuple):
            return tuple(float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{where}: {key}: {exc} (got {value!r})") from None
    return value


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
        known = {f.name for f in dataclasses.fields(cls)}
        bad = set(values) - known
        if bad:
            raise ScenarioError(f"{where}: unknown key(s) {', '.join(f'{sec}.{k}' for k in sorted(bad))}")
        kwargs = {k: _coerce(cls, k, v, f"{where}: {sec}") for k, v in values.items()}
        try:
            parts[sec] = cls(**kwargs)
        except ValueError as exc:
            raise ScenarioError(f"{where}: {sec}: {exc}") from None
    return Scenario(name=str(data.get("name", name)), **parts)


def load_scenario(path: str | Path | None = None, overrides: list[str] | None = None) -> Scenario:
    """Read a scenario YAML (None/'' = default.yaml; a bare name = a file in croprow_sim/scenarios)."""
    if not path:
        path = SCENARIO_DIR / "default.yaml"
    path = Path(path)
    if not path.exists() and (SCENARIO_DIR / f"{path}.yaml").exists():
        path = SCENARIO_DIR / f"{path}.yaml"
    if not path.is_file():
        raise ScenarioError(f"scenario file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: expected a mapping of sections ({', '.join(SECTIONS)})")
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
