"""TSM on curved rows (simulator label masks, no rendering): far-ahead bending must not tilt the line."""
import math

import cv2
import numpy as np
import pytest

from croprow_perception.rowline.tsm import TSMParams, triangle_scan
from croprow_sim.scenario import load_scenario
from croprow_sim.simulation import Simulation

pytestmark = [pytest.mark.sim]


def _theta_deg(line) -> float:
    return math.degrees(math.atan((line.lx2 - line.lx1) / line.height))


@pytest.mark.parametrize("x", [0.0, 2.0, 4.0])
def test_near_strip_keeps_the_local_row_direction_on_a_curve(x):
    sim = Simulation(load_scenario("hard", ["field.weed_density=0", "field.ground_roughness=0"]), render=False)
    sim.reset(x, 0.0, 0.0)  # on the central row, aligned with its tangent: the true Δθ is ≈ 0
    mask = cv2.resize(sim.label().astype(np.float32), (256, 256), interpolation=cv2.INTER_AREA)
    paper_anchor = triangle_scan(mask, TSMParams(near_strip_start=0.0))
    default = triangle_scan(mask)
    assert abs(_theta_deg(paper_anchor)) > 5.0  # the top strip sees the rows 4–13 m ahead, bent away
    assert abs(_theta_deg(default)) < 2.5
    assert abs(default.lx2 / default.width - 0.5) < 0.03
