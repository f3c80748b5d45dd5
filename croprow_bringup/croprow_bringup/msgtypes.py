"""Message types by name and messages as plain data (our rosidl_runtime_py)."""
from __future__ import annotations

import array
import importlib
import math

import numpy as np

from croprow_msgs_py.errors import DataError  # noqa: E402


class UnknownTypeError(DataError, LookupError):
    """The type name does not resolve to an installed ROS interface."""


def get_message(type_name: str):
    """'sensor_msgs/msg/Image' (or 'sensor_msgs/Image') → the message class."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise UnknownTypeError(f"not a ROS type name: {type_name!r}")
    pkg, kind, name = parts
    try:
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ImportError, AttributeError):
        raise UnknownTypeError(f"message type {type_name} is not installed") from None


def type_name(msg_or_cls) -> str:
    cls = msg_or_cls if isinstance(msg_or_cls, type) else type(msg_or_cls)
    pkg = cls.__module__.split(".")[0]
    return f"{pkg}/msg/{cls.__name__}"


def to_data(msg, max_array: int = 16):
    """Message → nested dicts/lists; long numeric arrays are summarised instead of printed."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {name: to_data(getattr(msg, name), max_array) for name in msg.get_fields_and_field_types()}
    if isinstance(msg, (bytes, bytearray, array.array, np.ndarray, memoryview)) or (
            isinstance(msg, list) and msg and not hasattr(msg[0], "get_fields_and_field_types")):
        n = len(msg)
        if n > max_array:
            return f"<{n} values>"
        return [to_data(v, max_array) for v in (list(msg) if not isinstance(msg, (bytes, bytearray)) else msg)]
    if isinstance(msg, (list, tuple)):
        return [to_data(v, max_array) for v in msg]
    if isinstance(msg, float):
        return msg if math.isfinite(msg) else str(msg)
    if isinstance(msg, np.generic):
        return msg.item()
    return msg


def flatten(data, prefix: str = "") -> dict:
    """Nested data → {'a.b.c': value} for CSV output."""
    out: dict = {}
    if isinstance(data, dict):
        for k, v in data.items():
            out.update(flatten(v, f"{prefix}{k}."))
    elif isinstance(data, list) and data and isinstance(data[0], (dict, list)):
        for i, v in enumerate(data):
            out.update(flatten(v, f"{prefix}{i}."))
    else:
        out[prefix[:-1]] = data
    return out
