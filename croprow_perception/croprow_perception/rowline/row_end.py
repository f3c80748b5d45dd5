"""End of the crop row (EOR): where the central row's plants end, on the ground (pure numpy).

The fitted ground curve (``curve.fit_ground_row``) is followed outward through the mask, image row
by image row (each one a line of constant ground x). Image rows with row pixels inside a band around
the curve are "plants"; runs of them at least ``MIN_SEGMENT`` long are row segments (a weed or a
clod is shorter), and segments closer together than ``max_gap_m`` are one row (a gap of missing
plants is not an end). The row ends where its last segment ends, but only when the view shows at
least ``max_gap_m + min_clear_m`` metres of empty row beyond it: otherwise the end may be a gap whose
far side lies out of sight, and no end is reported.

The mask ends at the top of the last plant's leaves, which the camera sees beyond the plant's foot:
a point at canopy height h seen from the camera height H lands on the ground H/(H − h) times as far.
Measured on the simulator's field (plants 6 ± 3 cm): the mask's end lay 6.6 % of the camera distance
too far at 1.0–4.6 m (0.07 m at 1.3 m, 0.31 m at 4.9 m), i.e. h = 5.5 cm; ``canopy_height_m`` undoes it.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from croprow_msgs_py.config import setting

from ..ground.curve import GroundRow, _ImageRows, image_rows
from ..ground.ground import GroundCamera

MIN_SEGMENT = 0.25  # m: a run of plants shorter than this (one weed, a clod) is not a row segment
JOIN = 0.25  # m: occupied image rows closer than this belong to one run (plant spacing ≈ 0.16 m)


@dataclass(frozen=True)
class RowEndParams:
    """How the end of the row is found (node parameters ``row_end.*``, flags ``--row-end-*``)."""

    # earlier names of fields: a value given by one is refused, naming the field's name now
    RENAMED: ClassVar[dict[str, str]] = {"max_gap": "max_gap_m", "min_clear": "min_clear_m",
                                         "max_range": "max_range_m", "band": "band_m",
                                         "canopy_height": "canopy_height_m"}
    enabled: bool = setting(True, "look for the end of the central row (distance ahead, confidence)")
    max_gap_m: float = setting(1.0, "m: missing plants up to this long are a gap in the row, not its end", 0.1, 5.0)
    min_clear_m: float = setting(0.5, "m of empty row beyond max_gap_m the view must show for full confidence",
                               0.05, 5.0)
    max_range_m: float = setting(6.5, "farthest ground distance searched (m): beyond it a row is a few pixels",
                               2.0, 30.0)
    band_m: float = setting(0.12, "half-width (m) of the band around the fitted row where plants count", 0.02, 1.0)
    canopy_height_m: float = setting(0.055, "m above the ground at which the last plant's far edge is seen "
                                          "(about the crop's height; 0 = none)", 0.0, 2.0)

    def __post_init__(self) -> None:
        if not (self.max_gap_m > 0 and self.min_clear_m > 0 and self.max_range_m > 0 and self.band_m > 0
                and self.canopy_height_m >= 0):
            raise ValueError("row_end: max_gap_m, min_clear_m, max_range_m, band_m > 0 and canopy_height_m >= 0")


@dataclass(frozen=True)
class RowEnd:
    """The end of the central row: ``distance`` m ahead of base_link along x, ``confidence`` 0..1."""

    distance: float
    lateral: float  # m, y of the row at its end (base_link)
    confidence: float
    visible_to: float  # m, how far the row could be seen


def row_segments(xs: np.ndarray, join: float = JOIN, min_length: float = MIN_SEGMENT) -> list[tuple[float, float]]:
    """Runs of sorted ground positions ``xs`` (no step longer than ``join``) at least ``min_length`` long."""
    if xs.size == 0:
        return []
    breaks = np.nonzero(np.diff(xs) > join)[0]
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks, [xs.size - 1]])
    return [(float(xs[a]), float(xs[b])) for a, b in zip(starts, ends) if xs[b] - xs[a] >= min_length]


def end_of_first_row(segments: list[tuple[float, float]], max_gap_m: float) -> float | None:
    """Far end of the first segment after joining those separated by ``max_gap_m`` or less."""
    if not segments:
        return None
    end = segments[0][1]
    for a, b in segments[1:]:
        if a - end > max_gap_m:
            break
        end = b
    return end


def find_row_end(mask: np.ndarray, camera: GroundCamera, row: GroundRow,
                 params: RowEndParams = RowEndParams(), rows: _ImageRows | None = None) -> RowEnd | None:
    """The end of ``row`` in the boolean ``mask`` (``camera`` of the image it was made from), or None
    when the row runs on out of sight or is not seen well enough to tell. ``rows``: ``image_rows`` of
    this mask, when already built."""
    h, w = mask.shape
    cam = camera.scaled(w, h)
    img = (rows or image_rows(mask, camera, params.max_range_m)).within(params.max_range_m)
    if img.rows.size < 8:
        return None
    centre_u = img.centre_of(row.y_at(img.gx))
    mass, _, half = img.band(centre_u, params.band_m)
    inside = (centre_u >= 0) & (centre_u <= w - 1)  # where the row is in the picture at all
    if not inside.any():
        return None
    occupied = inside & (mass >= np.maximum(1.0, 0.25 * half))
    order = np.argsort(img.gx)
    xs = img.gx[order][occupied[order]]
    visible_to = float(img.gx[inside].max())
    end = end_of_first_row(row_segments(xs), params.max_gap_m)
    if end is None:
        return None
    clear = visible_to - end - params.max_gap_m
    if clear <= 0:
        return None  # the empty stretch beyond could still be a gap
    fwd = cam.mount.forward_m
    ratio = 1.0 - min(params.canopy_height_m, 0.9 * cam.mount.height_m) / cam.mount.height_m
    distance = fwd + (end - fwd) * ratio
    return RowEnd(distance, float(row.y_at(distance)), float(min(1.0, clear / params.min_clear_m)), visible_to)
