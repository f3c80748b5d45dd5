"""Session 13: the ground curve's offset on rendered frames of the default scenario (robot on the row,
heading 0, true lateral −2 / 0 / +2 cm, 12 positions along it) for the 192 px and the 224x160 models.

    MUJOCO_GL=egl python docs/results/perception_v2/wide_input/sim_offset_probe.py [MODEL ...]

Measured: 192 px 1.41 / −0.75 / −2.75 cm, 224x160 2.03 / 0.27 / −2.31 cm (the row's offset is −lateral):
the new model is the nearer to the truth on still frames. Session 19 (`… sim_offset_probe.py
croprow_unet_224x160.pt croprow_unet_256x112.pt`): see docs/results/perception_v2/README.md, "session 19".
"""
import sys

import numpy as np

from croprow_perception.detector import CropRowDetector
from croprow_sim.scenario import load_scenario
from croprow_sim.simulation import Simulation

LATERALS = (-0.02, 0.0, 0.02)


def main(models: list[str]) -> None:
    dets = {m: CropRowDetector(m, threads=2) for m in models}
    sim = Simulation(load_scenario("default"))
    offsets: dict[str, dict[float, list]] = {m: {lat: [] for lat in LATERALS} for m in dets}
    headings: dict[str, list] = {m: [] for m in dets}  # the robot points along the row: the truth is 0
    try:
        for x in np.arange(0.0, 3.0, 0.25):
            for lat in LATERALS:
                sim.reset(float(x), lateral=lat)
                rgb = sim.render()
                for m, d in dets.items():
                    g = d.detect(rgb).ground
                    offsets[m][lat].append(g.offset if g is not None else np.nan)
                    headings[m].append(np.degrees(g.heading) if g is not None else np.nan)
    finally:
        sim.close()
    for m, per in offsets.items():
        cm = {lat: round(float(np.nanmean(v)) * 100, 2) for lat, v in per.items()}
        print(f"{m}: the row's offset at true lateral {LATERALS} m: {cm} cm; heading mean "
              f"{np.nanmean(headings[m]):+.3f}°, mean |heading| {np.nanmean(np.abs(headings[m])):.3f}°")


if __name__ == "__main__":
    main(sys.argv[1:] or ["croprow_unet_192.pt", "croprow_unet_224x160.pt"])
