"""Parameter dataclasses as ROS parameters, validated and applied live (nav2 RPP's ParameterHandler).

Every node parameter is a field of a dataclass declared with ``config.setting``. The handler declares
the fields (with description, range and read-only flag), builds the dataclass from the start-up
values, and on ``ros2 param set`` rebuilds it: a value the dataclass rejects is refused with its
reason and changes nothing; an accepted one is applied at once through ``on_change``. Fields marked
``live=False`` (topics, model, device…) are declared read-only, so setting them is refused by ROS
itself instead of reporting success and changing nothing.
"""
from __future__ import annotations

from typing import Any, Callable

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult

from .config import Setting, build, describe, refuse_renamed
from .errors import ConfigError, StartupError


def descriptor(s: Setting) -> ParameterDescriptor:
    """The ROS descriptor of one setting: description, numeric range, read-only."""
    desc = ParameterDescriptor(description=s.doc, read_only=not s.live)
    if s.low is not None and s.high is not None and not isinstance(s.default, bool):
        if isinstance(s.default, int):
            desc.integer_range = [IntegerRange(from_value=int(s.low), to_value=int(s.high), step=1)]
        elif isinstance(s.default, float):
            desc.floating_point_range = [FloatingPointRange(from_value=float(s.low), to_value=float(s.high))]
    return desc


class ParameterHandler:
    """Declares parameter groups on ``node`` and keeps each group's dataclass valid and current.

    ``groups`` maps a group key to ``(dataclass, name prefix)``, e.g.
    ``{"node": (PerceptionSettings, ""), "tsm": (TSMParams, "tsm.")}``; ``handler["tsm"]`` is the
    current TSMParams. ``on_change(key, value)`` is called after an accepted live update.
    """

    def __init__(self, node, groups: dict[str, tuple[type, str]],
                 on_change: Callable[[str, Any], None] | None = None) -> None:
        self.node = node
        self.on_change = on_change
        self._values: dict[str, Any] = {}
        self._owner: dict[str, tuple[str, str]] = {}  # ROS name → (group key, field name)
        # rclpy keeps every -p and params-file value here, declared or not: an earlier name would be ignored
        given = getattr(node, "_parameter_overrides", {})
        for key, (cls, prefix) in groups.items():
            try:
                refuse_renamed(cls, [n[len(prefix):] for n in given if n.startswith(prefix)],
                               f"{node.get_name()} parameters", prefix)
            except ConfigError as exc:
                raise StartupError(str(exc)) from None
            start = {}
            for s in describe(cls):
                name = prefix + s.name
                if name in self._owner:
                    raise ValueError(f"parameter {name} is declared by two groups")
                self._owner[name] = (key, s.name)
                start[s.name] = node.declare_parameter(name, s.default, descriptor(s)).value
            try:
                self._values[key] = build(cls, start, where=f"{node.get_name()} parameters")
            except ConfigError as exc:
                raise StartupError(str(exc)) from None
        node.add_on_set_parameters_callback(self._on_set)

    def __getitem__(self, key: str) -> Any:
        return self._values[key]

    def _on_set(self, parameters) -> SetParametersResult:
        changes: dict[str, dict[str, Any]] = {}
        for p in parameters:
            if p.name in self._owner:  # others (use_sim_time, …) are rclpy's own
                key, name = self._owner[p.name]
                changes.setdefault(key, {})[name] = p.value
        updated = {}
        try:
            for key, values in changes.items():
                updated[key] = build(type(self._values[key]), values, base=self._values[key])
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._values.update(updated)
        for key, value in updated.items():
            if self.on_change is not None:
                self.on_change(key, value)
            self.node.get_logger().info(f"parameters updated: {', '.join(sorted(changes[key]))}")
        return SetParametersResult(successful=True)
