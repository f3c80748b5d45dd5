"""Declare node parameters once, with descriptors, from a plain specification."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor


@dataclass(frozen=True)
class Param:
    """One node parameter: default, description and an optional numeric range."""

    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = False


def declare(node, spec: dict[str, Param]) -> dict[str, Any]:
    """Declare every parameter of ``spec`` on ``node``; returns name → current value."""
    values = {}
    for name, p in spec.items():
        desc = ParameterDescriptor(description=p.description, read_only=p.read_only)
        if p.low is not None and p.high is not None:
            if isinstance(p.default, bool) or not isinstance(p.default, (int, float)):
                raise TypeError(f"parameter {name}: a range needs a numeric default")
            if isinstance(p.default, int):
                desc.integer_range = [IntegerRange(from_value=int(p.low), to_value=int(p.high), step=1)]
            else:
                desc.floating_point_range = [FloatingPointRange(from_value=float(p.low), to_value=float(p.high))]
        values[name] = node.declare_parameter(name, p.default, desc).value
    return values


def as_ros_args(params: dict[str, Any]) -> list[str]:
    """``-p name:=value`` pairs for a node command line."""
    out: list[str] = []
    for k, v in params.items():
        val = str(v).lower() if isinstance(v, bool) else str(v)
        out += ["-p", f"{k}:={val}"]
    return out
