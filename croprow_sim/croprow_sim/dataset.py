"""``croprow sim dataset``: rendered image + row-label pairs in the CRDLD layout."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np

from .scenario import Scenario
from .simulation import Simulation


def _varied(sc: Scenario, rng: np.random.Generator) -> Scenario:
    """A random variation of the scenario's field, light and soil (for training data)."""
    f = sc.field
    soil = tuple(float(c) for c in np.clip(np.array(f.soil_color) * rng.uniform(0.7, 1.3) +
                                           rng.normal(0, 0.03, 3), 0.1, 0.9))
    field = dataclasses.replace(
        f, seed=int(rng.integers(0, 1 << 30)), plant_height=float(rng.uniform(0.04, 0.14)),
        plant_height_spread=0.02, leaf_length=float(rng.uniform(0.06, 0.2)),
        curvature=float(rng.choice([0.0, rng.uniform(-0.04, 0.04)])),
        gap_probability=float(rng.choice([0.0, rng.uniform(0.01, 0.06)])),
        weed_density=float(rng.choice([0.0, rng.uniform(1, 12)])), soil_color=soil,
        soil_roughness=float(rng.uniform(0.2, 1.0)), light_intensity=float(rng.uniform(0.4, 1.0)),
        light_direction=(float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), -float(rng.uniform(0.3, 1.0))),
        row_spacing=float(rng.uniform(0.5, 0.75)), row_count=14)
    cam = dataclasses.replace(sc.camera, mount_height=float(rng.uniform(0.6, 1.1)),
                              pitch_deg=float(rng.uniform(-32, -18)))
    return dataclasses.replace(sc, field=field, camera=cam)


def write_dataset(sc: Scenario, out: Path, n: int, seed: int = 0, vary: bool = False, size: int = 512,
                  progress: bool = True) -> int:
    """Render ``n`` random poses (heading ±20°, lateral ±0.15 m) with their label masks."""
    from tqdm import tqdm

    rng = np.random.default_rng(seed)
    (out / "image").mkdir(parents=True, exist_ok=True)
    (out / "label").mkdir(parents=True, exist_ok=True)
    per_field = 10 if vary else n
    sim = None
    for i in tqdm(range(n), desc="sim dataset", unit="img", disable=not progress):
        if sim is None or i % per_field == 0:
            if sim is not None:
                sim.close()
            sim = Simulation(_varied(sc, rng) if vary else sc)
        sim.reset(float(rng.uniform(0.0, sim.scenario.field.row_length - 2.0)), float(rng.uniform(-0.15, 0.15)),
                  float(rng.uniform(-20, 20)))
        rgb, label = sim.render(), sim.label()
        if size:
            rgb = cv2.resize(rgb, (size, size), interpolation=cv2.INTER_AREA)
            label = cv2.resize(label, (size // 2, size // 2), interpolation=cv2.INTER_AREA)
            label = ((label > 90) * 255).astype(np.uint8)
        cv2.imwrite(str(out / "image" / f"{i}.jpg"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
                    [cv2.IMWRITE_JPEG_QUALITY, 92])
        cv2.imwrite(str(out / "label" / f"{i}.png"), label)
    if sim is not None:
        sim.close()
    return n
