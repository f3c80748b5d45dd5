"""The controller's mission state (the JSON record on ``names.MISSION``) to and from
``croprow_interfaces/msg/MissionState``. Distances that are not known are None in the record, NaN in the
message."""
from __future__ import annotations

import math

MISSION_TYPE = "croprow_interfaces/msg/MissionState"
# the record's keys, as croprow_control's node publishes them
MISSION_FIELDS = ("armed", "state", "reason", "rows_done", "turns", "at_row_end", "along_row_m", "to_row_end_m",
                  "row_spacing_m", "stop_reason")
_DISTANCES = ("along_row_m", "to_row_end_m", "row_spacing_m")


def mission_to_msg(values: dict, stamp=None, frame_id: str = ""):
    """A MissionState from the record ``values`` (keys MISSION_FIELDS; ``stamp`` a builtin_interfaces Time)."""
    from croprow_interfaces.msg import MissionState

    missing = [k for k in MISSION_FIELDS if k not in values]
    if missing:
        raise KeyError(f"mission record lacks {', '.join(missing)}")
    msg = MissionState()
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
