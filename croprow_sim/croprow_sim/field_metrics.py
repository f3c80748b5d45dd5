"""Whole-field trial metrics from the robot's true path over a generated field; pure numpy.

A trial is the list of frames (time, x, y, yaw, mission state, rows done). From the field's ground
truth (each row's first and last plant) it measures where the robot stopped at each row end, which
row it entered after each turn, its errors 1.5 m into each new row, departures from the row it
drove, and how far into the headland it went.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .field import Field

REENTRY_AT = 1.5  # m past the new row's first plant where the re-entry errors are taken
HALF_LENGTH = 0.495  # m, Husky A200 (0.99 × 0.67 m): the headland reach counts the body, not the base
HALF_WIDTH = 0.335


@dataclass(frozen=True)
class Frame:
    t: float
    x: float
    y: float
    yaw: float
    state: str  # the controller's mission state (croprow_control/mission.py), "" before the first
    rows_done: int


def departure_limit(spacing: float) -> float:
    """m off the row that counts as leaving it: the paper's 0.3 m, less where rows are closer."""
    return min(0.3, spacing / 2 - 0.05)


def _row_ends(fld: Field) -> np.ndarray:
    return np.array([fld.row_extent(i) for i in range(len(fld.row_offsets))])


def trial_metrics(fld: Field, frames: list[Frame], side_first: int = 1) -> dict:
    """Metrics of one trial (signs: ``side_first`` +1 when the first turn is to the left)."""
    ends = _row_ends(fld)
    start = frames[0]
    row0, dir0, _, _ = fld.errors(start.x, start.y, start.yaw)
    stops, entries, departed = [], [], False
    row, direction = row0, dir0
    expected_row = row0
    limit = departure_limit(fld.params.row_spacing)
    lo, hi = float(np.nanmin(ends[:, 0])), float(np.nanmax(ends[:, 1]))
    headland = 0.0
    pending_entry: dict | None = None
    passes: list[dict] = []
    lat_pass: list[float] = []  # the current pass's errors while following, inside the row's extent
    head_pass: list[float] = []
    for prev, f in zip(frames, frames[1:]):
        r, d, he, lat = fld.errors(f.x, f.y, f.yaw)
        reach = HALF_LENGTH * abs(math.cos(f.yaw)) + HALF_WIDTH * abs(math.sin(f.yaw))  # the body along x
        headland = max(headland, f.x + reach - hi, lo - (f.x - reach))
        if f.rows_done > prev.rows_done:  # stopped at a row end
            first, last = ends[row]
            stops.append(float(f.x - last) if direction > 0 else float(first - f.x))
            passes.append(_pass(row, lat_pass, head_pass))
            lat_pass, head_pass = [], []
        if f.state == "enter" and prev.state != "enter":  # a turn ended: which row is it in?
            pending_entry = {"row": r, "direction": d, "expected": expected_row + _next(side_first, len(entries),
                                                                                          direction)}
        inside = ends[r, 0] <= f.x <= ends[r, 1]
        if pending_entry is not None:
            first, last = ends[pending_entry["row"]]
            into = (f.x - first) if pending_entry["direction"] > 0 else (last - f.x)
            if into >= REENTRY_AT:
                entries.append({"row": r, "expected_row": pending_entry["expected"],
                                "correct": r == pending_entry["expected"], "lateral_cm": float(abs(lat) * 100),
                                "heading_deg": float(abs(math.degrees(he)))})
                expected_row = pending_entry["expected"]
                row, direction = r, pending_entry["direction"]
                pending_entry = None
        elif f.state in ("follow", "end_approach") and inside and (abs(lat) > limit or r != row):
            departed = True
        if f.state in ("follow", "end_approach") and inside and r == row and pending_entry is None:
            lat_pass.append(lat)
            head_pass.append(he)
    if lat_pass:  # a pass that did not reach its row end (a departure, the frame limit)
        passes.append(_pass(row, lat_pass, head_pass))
    return {"rows_completed": len(stops), "row_end_stop_errors_m": stops, "entries": entries, "passes": passes,
            "departed": departed, "max_headland_m": float(headland), "duration_s": frames[-1].t - frames[0].t,
            "final_state": frames[-1].state}


def _pass(row: int, lat: list[float], head: list[float]) -> dict:
    """Cross-track error RMS and maximum of one pass along a row (the form of ISO 12188-2's tests), and its
    heading error RMS: the frames spent following the row inside its extent."""
    a, h = np.abs(np.array(lat, float)), np.degrees(np.abs(np.array(head, float)))
    return {"row": int(row), "frames": int(a.size),
            "xte_rms_cm": float(np.sqrt(np.mean(a ** 2)) * 100) if a.size else None,
            "xte_max_cm": float(a.max() * 100) if a.size else None,
            "heading_rms_deg": float(np.sqrt(np.mean(h ** 2))) if h.size else None}


def _next(side_first: int, turn: int, direction: int) -> int:
    """Row index step of a serpentine's ``turn``-th turn (rows are numbered along +y)."""
    side = side_first if turn % 2 == 0 else -side_first
    return side * direction


def summarise(per_trial: list[dict], headland_width: float) -> dict:
    stops = [e for m in per_trial for e in m["row_end_stop_errors_m"]]
    entries = [e for m in per_trial for e in m["entries"]]
    passes = [x for m in per_trial for x in m.get("passes", []) if x["frames"]]

    def stat(values, fn):
        return float(fn(values)) if len(values) else None

    return {
        "trials": len(per_trial),
        "rows_completed": int(sum(m["rows_completed"] for m in per_trial)),
        "row_end_stops": len(stops),
        "row_end_stop_error_m": {"mean": stat(stops, np.mean), "mean_abs": stat([abs(e) for e in stops], np.mean),
                                 "min": stat(stops, np.min), "max": stat(stops, np.max)},
        "stops_within_window": int(sum(-0.2 <= e <= 0.5 for e in stops)),
        "entries": len(entries),
        "correct_row_rate": stat([e["correct"] for e in entries], np.mean),
        "reentry_lateral_cm": {"mean": stat([e["lateral_cm"] for e in entries], np.mean),
                               "max": stat([e["lateral_cm"] for e in entries], np.max)},
        "reentry_heading_deg": {"mean": stat([e["heading_deg"] for e in entries], np.mean),
                                "max": stat([e["heading_deg"] for e in entries], np.max)},
        "departures": int(sum(m["departed"] for m in per_trial)),
        "xte_rms_cm": stat([x["xte_rms_cm"] for x in passes], lambda v: np.sqrt(np.mean(np.square(v)))),
        "xte_max_cm": stat([x["xte_max_cm"] for x in passes], np.max),
        "max_headland_m": stat([m["max_headland_m"] for m in per_trial], np.max),
        "headland_width_m": headland_width,
        "turns_inside_headland": all(m["max_headland_m"] <= headland_width for m in per_trial),
    }
