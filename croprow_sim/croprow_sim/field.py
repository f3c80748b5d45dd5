"""Procedural crop-row field (paper Table 4 defaults); pure numpy.

World frame: x along the rows (rows are sown from x = 0 to x = row_length + row_extension), y to
the left, z up. Row i's centre line is y = y_i + curvature·x²/2 (constant curvature, 1/m). Beyond
both ends lies a headland of ``headland_width`` metres (bare soil, or grass/weeds at
``headland_weeds`` per m²), where a robot turns into the next row.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from croprow_msgs_py.config import setting


@dataclass(frozen=True)
class FieldParams:
    """Every knob of the generated field; defaults follow the paper's Table 4."""

    row_spacing: float = setting(0.60, "m between row centre lines")
    plant_spacing: float = setting(0.16, "m between seeds along a row")
    plant_jitter: float = setting(0.02, "m standard deviation of plant position")
    plant_height: float = setting(0.06, "m mean plant height (growth stage)")
    plant_height_spread: float = setting(0.03, "m uniform ± spread of plant height")
    leaf_length: float = setting(0.09, "m mean leaf length")
    row_length: float = setting(6.0, "m of row a trial follows (paper: 6 m)")
    row_extension: float = setting(
        12.0, "m the rows continue past row_length, so that the field does not end inside the view (0 = end)")
    row_count: int = setting(20, "number of rows")
    headland_width: float = setting(3.0, "m of unsown headland before x = 0 and beyond the rows' end")
    headland_weeds: float = setting(0.0, "weeds (grass tufts) per m² in the headlands")
    curvature: float = setting(0.0, "1/m row curvature (0 = straight)")
    gap_probability: float = setting(0.0, "chance that a gap (missing plants) starts at a seed")
    gap_length: float = setting(0.5, "m mean length of a gap")
    weed_density: float = setting(0.0, "weeds per m² between the rows")
    soil_color: tuple = setting((0.42, 0.36, 0.30), "RGB 0..1 mean soil colour")
    leaf_color: tuple = setting((0.22, 0.52, 0.16), "RGB 0..1 mean colour of the crop's leaves (each plant varies "
                                                    "about it; weeds keep theirs)")
    soil_roughness: float = setting(0.5, "0..1 contrast of stones and clods in the soil texture")
    light_direction: tuple = setting((0.3, 0.4, -1.0), "direction of the sun light")
    light_intensity: float = setting(0.8, "0..1 diffuse strength of the sun")
    shadows: bool = setting(True, "cast shadows")
    ground_roughness: float = setting(0.0, "deg amplitude of pitch/roll disturbances")
    seed: int = setting(0, "random seed of the field")

    def __post_init__(self) -> None:
        positive = ("row_spacing", "plant_spacing", "plant_height", "leaf_length", "row_length", "gap_length")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        nonneg = ("plant_jitter", "plant_height_spread", "weed_density", "ground_roughness", "row_extension",
                  "headland_width", "headland_weeds")
        for name in nonneg:
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.row_count < 1:
            raise ValueError(f"row_count must be >= 1, got {self.row_count}")
        if not 0 <= self.gap_probability <= 1:
            raise ValueError(f"gap_probability must be within 0..1, got {self.gap_probability}")
        if not 0 <= self.light_intensity <= 1 or not 0 <= self.soil_roughness <= 1:
            raise ValueError("light_intensity and soil_roughness must be within 0..1")
        if len(self.soil_color) != 3 or len(self.light_direction) != 3 or len(self.leaf_color) != 3:
            raise ValueError("soil_color, leaf_color and light_direction need 3 values")
        if not all(0 <= c <= 1 for c in self.leaf_color):
            raise ValueError("leaf_color must be within 0..1")
        if self.plant_height_spread >= self.plant_height:
            raise ValueError("plant_height_spread must be smaller than plant_height")



@dataclass
class Plant:
    x: float
    y: float
    yaw: float
    height: float
    leaf_length: float
    leaves: int
    weed: bool = False
    row: int = -1  # index of the row a crop plant was sown in (-1 for weeds)


@dataclass
class Field:
    params: FieldParams
    row_offsets: np.ndarray  # y_i of each row at x = 0
    plants: list[Plant]

    def row_y(self, i: int, x: np.ndarray | float) -> np.ndarray | float:
        """Lateral position of row i's centre line at x."""
        return self.row_offsets[i] + 0.5 * self.params.curvature * np.asarray(x) ** 2

    def row_heading(self, x: float) -> float:
        """Direction of every row at x (rad, world frame)."""
        return float(np.arctan(self.params.curvature * x))

    def nearest_row(self, x: float, y: float) -> int:
        return int(np.argmin(np.abs(self.row_y(np.arange(len(self.row_offsets)), x) - y)))

    @property
    def central_row(self) -> int:
        """The row the robot starts on (the one nearest y = 0)."""
        return int(np.argmin(np.abs(self.row_offsets)))

    def row_extent(self, i: int) -> tuple[float, float]:
        """x of the first and the last crop plant of row ``i`` (ground truth of the row's two ends)."""
        xs = [pl.x for pl in self.plants if pl.row == i]
        return (min(xs), max(xs)) if xs else (float("nan"), float("nan"))

    def errors(self, x: float, y: float, yaw: float) -> tuple[int, int, float, float]:
        """(row, direction, heading error rad, lateral m) against the row nearest the robot, in its
        direction of travel (+1 along x, −1 back): heading error > 0 when the robot points left of the
        row, lateral > 0 when it is left of it (REP-103, as for the central row)."""
        row = self.nearest_row(x, y)
        heading = self.row_heading(x)
        rel = math.atan2(math.sin(yaw - heading), math.cos(yaw - heading))
        direction = 1 if abs(rel) <= math.pi / 2 else -1
        if direction < 0:
            rel = math.atan2(math.sin(rel + math.pi), math.cos(rel + math.pi))
        lateral = direction * (y - float(self.row_y(row, x))) * math.cos(heading)
        return row, direction, rel, lateral


def generate_field(p: FieldParams = FieldParams()) -> Field:
    """Sow the rows (with gaps and jitter) and scatter weeds; deterministic for a seed."""
    rng = np.random.default_rng(p.seed)
    offsets = (np.arange(p.row_count) - (p.row_count - 1) // 2) * p.row_spacing
    plants: list[Plant] = []
    n_seeds = int((p.row_length + p.row_extension) / p.plant_spacing) + 1
    for row, y0 in enumerate(offsets):
        gap_left = 0.0
        for k in range(n_seeds):
            x = k * p.plant_spacing
            if gap_left > 0:
                gap_left -= p.plant_spacing
                continue
            if p.gap_probability and rng.random() < p.gap_probability:
                gap_left = rng.exponential(p.gap_length)
                continue
            px = x + rng.normal(0, p.plant_jitter)
            py = y0 + 0.5 * p.curvature * px ** 2 + rng.normal(0, p.plant_jitter)
            h = p.plant_height + rng.uniform(-p.plant_height_spread, p.plant_height_spread)
            scale = h / p.plant_height
            plants.append(Plant(px, py, rng.uniform(0, 2 * np.pi), h, p.leaf_length * scale * rng.uniform(0.8, 1.2),
                                int(rng.integers(4, 7)), row=row))
    end = (n_seeds - 1) * p.plant_spacing
    area_y = (offsets[0] - p.row_spacing, offsets[-1] + p.row_spacing)
    # weeds between the rows (they reach into the headlands by a metre), then grass in the headlands
    _scatter_weeds(plants, rng, p, p.weed_density, (-1.0, p.row_length + p.row_extension + 1.0), area_y)
    _scatter_weeds(plants, rng, p, p.headland_weeds, (-p.headland_width, -0.3), area_y)
    _scatter_weeds(plants, rng, p, p.headland_weeds, (end + 0.3, end + p.headland_width), area_y)
    return Field(p, offsets.astype(float), plants)


def _scatter_weeds(plants: list[Plant], rng, p: FieldParams, density: float, area_x: tuple, area_y: tuple) -> None:
    """Small weeds at ``density`` per m² over area_x × area_y (y follows the rows' curvature)."""
    if density <= 0 or area_x[1] <= area_x[0]:
        return
    n = rng.poisson(density * (area_x[1] - area_x[0]) * (area_y[1] - area_y[0]))
    for _ in range(n):
        wx, wy = rng.uniform(*area_x), rng.uniform(*area_y)
        wy += 0.5 * p.curvature * wx ** 2
        plants.append(Plant(wx, wy, rng.uniform(0, 2 * np.pi), 0.02, p.leaf_length * rng.uniform(0.2, 0.5),
                            int(rng.integers(3, 6)), weed=True))
