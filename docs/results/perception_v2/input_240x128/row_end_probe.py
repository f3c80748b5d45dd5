"""Where each model places the sim's row end (session 16): the rendered default field with rows
that end (tests/test_row_end.py's FIELD), the robot ``ahead`` m before the central row's last plant,
several field seeds; prints the signed error (estimate − truth, m) per model and distance.

    python docs/results/perception_v2/input_240x128/row_end_probe.py MODEL [MODEL ...]
"""
from __future__ import annotations

import sys

import numpy as np

from croprow_perception.detector import CropRowDetector
from croprow_sim.scenario import load_scenario
from croprow_sim.simulation import Simulation

FIELD = ["field.row_extension=0", "field.row_length=6", "field.row_count=7"]
AHEAD = (1.5, 2.4, 3.0, 3.5, 4.0, 4.5)
SEEDS = tuple(range(8))


def frames():
    """(seed, ahead, rgb) for every seed and distance."""
    for seed in SEEDS:
        sim = Simulation(load_scenario("default", FIELD + [f"field.seed={seed}"]))
        try:
            last = sim.field.row_extent(sim.field.central_row)[1]
            for ahead in AHEAD:
                sim.reset(last - ahead)
                yield seed, ahead, sim.render()
        finally:
            sim.close()


def main(models: list[str]) -> None:
    shots = list(frames())
    for path in models:
        det = CropRowDetector(path, threads=2)
        errs: dict[float, list[float]] = {a: [] for a in AHEAD}
        for _, ahead, rgb in shots:
            line = det.detect(rgb).to_line()
            errs[ahead].append(line.row_end_m - ahead if line.has_row_end else np.nan)
        print(path)
        for a in AHEAD:
            e = np.array(errs[a])
            seen = e[np.isfinite(e)]
            tail = "   never seen"
            if seen.size:
                tail = f"   mean {seen.mean():+.3f}, largest |error| {np.abs(seen).max():.3f}"
            print(f"  {a:.1f} m: " + " ".join(f"{x:+.3f}" for x in e) + tail)


if __name__ == "__main__":
    main(sys.argv[1:])
