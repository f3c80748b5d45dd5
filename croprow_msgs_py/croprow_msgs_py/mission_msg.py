"""The controller's mission state on the wire: its record (a dict, keys ``MISSION_FIELDS``) as
``croprow_interfaces/msg/MissionState`` (``mission_to_msg`` / ``mission_from_msg``), or the earlier
encoding, the record as JSON in a ``std_msgs/msg/String``. ``decode_mission`` reads either, so bags
recorded with the JSON encoding still replay (``upgrade_mission_data`` turns their messages into the typed
one). Distances that are not known are None in the record,
NaN in the message.

The mission topic (``names.MISSION``) carries ``MISSION_TYPE``: nodes and tools create its publishers and
subscriptions with ``mission_message_type()``, publish ``encode_mission(record)`` and read with
``decode_mission``, so that no one else names the type. croprow_interfaces is imported only when its
message is made.
"""
from __future__ import annotations

import json
import math

from .errors import MissionMessageError

__all__ = ["MISSION_TYPE", "JSON_MISSION_TYPE", "MISSION_TYPES", "MISSION_FIELDS", "MissionMessageError",
           "mission_message_type", "encode_mission", "decode_mission", "mission_to_msg", "mission_from_msg",
           "upgrade_mission_data"]

MISSION_TYPE = "croprow_interfaces/msg/MissionState"  # the type of the mission topic (names.MISSION)
JSON_MISSION_TYPE = "std_msgs/msg/String"  # the earlier encoding (old bags): the record as JSON
MISSION_TYPES = (MISSION_TYPE, JSON_MISSION_TYPE)
# the record's keys, as croprow_control's node publishes them
MISSION_FIELDS = ("armed", "state", "reason", "rows_done", "turns", "at_row_end", "along_row_m", "to_row_end_m",
                  "row_spacing_m", "stop_reason")
_DISTANCES = ("along_row_m", "to_row_end_m", "row_spacing_m")


def mission_message_type() -> type:
    """The message class of ``MISSION_TYPE``, for the mission topic's publishers and subscriptions."""
    from croprow_interfaces.msg import MissionState

    return MissionState


def encode_mission(values: dict, stamp=None, frame_id: str = ""):
    """The record ``values`` as the mission topic's message (``MISSION_TYPE``)."""
    return mission_to_msg(values, stamp, frame_id)


def mission_to_msg(values: dict, stamp=None, frame_id: str = ""):
    """A MissionState from the record ``values`` (keys MISSION_FIELDS; ``stamp`` a builtin_interfaces Time)."""
    missing = [k for k in MISSION_FIELDS if k not in values]
    if missing:
        raise KeyError(f"mission record lacks {', '.join(missing)}")
    msg = mission_message_type()()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.armed = bool(values["armed"])
    msg.state, msg.reason = str(values["state"]), str(values["reason"])
    msg.rows_done, msg.turns = int(values["rows_done"]), int(values["turns"])
    msg.at_row_end, msg.stop_reason = str(values["at_row_end"]), str(values["stop_reason"] or "")
    for k in _DISTANCES:
        setattr(msg, k, math.nan if values[k] is None else float(values[k]))
    return msg


def mission_from_msg(msg) -> dict:
    """The record (keys MISSION_FIELDS) of a MissionState."""
    out = {k: getattr(msg, k) for k in MISSION_FIELDS}
    for k in _DISTANCES:
        out[k] = None if math.isnan(out[k]) else out[k]
    return out


def decode_mission(msg) -> dict:
    """The mission record from either message type (``MISSION_TYPES``): the typed message or the JSON
    String of older graphs and bags; MissionMessageError when it is neither or does not decode."""
    data = getattr(msg, "data", None)
    if isinstance(data, str):  # std_msgs/String: duck-typed, so that this contract needs no std_msgs
        try:
            record = json.loads(data)
        except ValueError as exc:
            raise MissionMessageError(f"mission state String is not JSON: {exc}") from None
        if not isinstance(record, dict):
            raise MissionMessageError(f"mission state JSON is a {type(record).__name__}, not a record")
        return record
    if all(hasattr(msg, k) for k in MISSION_FIELDS):
        return mission_from_msg(msg)
    raise MissionMessageError(f"{type(msg).__module__}.{type(msg).__name__} is not a mission state message "
                              f"({', '.join(MISSION_TYPES)})")


# what an old record that lacks a field of MISSION_FIELDS is given when it is upgraded
_UPGRADE_DEFAULTS = {"armed": False, "state": "", "reason": "", "rows_done": 0, "turns": 0, "at_row_end": "",
                     "stop_reason": "", **{k: None for k in _DISTANCES}}


def upgrade_mission_data(data: bytes) -> bytes:
    """A serialized JSON String mission state (``JSON_MISSION_TYPE``, old bags) serialized as ``MISSION_TYPE``,
    so that a replay of an old bag puts the live type on the mission topic; a field the old record lacks takes
    its empty value (no distance, no rows). MissionMessageError when it does not decode."""
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import String

    try:
        old = deserialize_message(bytes(data), String)
    except Exception as exc:  # noqa: BLE001 — rclpy raises its own error types for bad CDR
        raise MissionMessageError(f"not a serialized {JSON_MISSION_TYPE}: {exc}") from None
    record = decode_mission(old)
    try:
        return serialize_message(mission_to_msg({**_UPGRADE_DEFAULTS, **record}))
    except (TypeError, ValueError) as exc:
        raise MissionMessageError(f"mission state JSON has a field of the wrong type: {exc}") from None
