"""Seconds (float) → builtin_interfaces/Time, safe at whole-second boundaries."""
from __future__ import annotations

from builtin_interfaces.msg import Time


def to_time(seconds: float) -> Time:
    """Round to the nanosecond first, then split: 9.9999999999996 s is (10, 0), not (9, 0)."""
    ns = int(round(seconds * 1e9))
    if ns < 0:
        raise ValueError(f"negative time {seconds!r} s")
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
