"""croprow calibrate's algorithm on random simulated mounts: rendered aligned depth + simulated IMU.

Run from the repository root (MUJOCO_GL=egl):  python docs/results/calibration/mounts.py
Writes docs/results/calibration/mounts.md and mounts.json next to this file.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from croprow_perception.ground.calibration import Intrinsics, calibrate
from croprow_sim.scenario import load_scenario
from croprow_sim.simulation import Simulation

HERE = Path(__file__).resolve().parent
MOUNTS, SEED = 24, 2026
DEPTH_FRAMES, IMU_SAMPLES = 3, 200  # 2 s of IMU at 100 Hz, three depth frames


def mounts(n: int = MOUNTS, seed: int = SEED) -> list[tuple[float, float, float]]:
    """(height m, pitch deg, roll deg): height 0.6–1.2 m, pitch −40…−15°, roll ±3°."""
    rng = np.random.default_rng(seed)
    return [(float(rng.uniform(0.6, 1.2)), float(rng.uniform(-40, -15)), float(rng.uniform(-3, 3)))
            for _ in range(n)]


def scenario(height: float, pitch: float, roll: float, seed: int):
    return load_scenario(None, [f"camera.mount_height={height}", f"camera.pitch_deg={pitch}",
                                f"camera.roll_deg={roll}", f"field.seed={seed}", "field.row_count=9"])


def measure(sc):
    """calibrate() on a standing robot's rendered depth and IMU window in scenario ``sc``."""
    sim = Simulation(sc)
    try:
        imu = [sim.imu_sample() for _ in range(IMU_SAMPLES)]
        depth = [sim.render_depth() for _ in range(DEPTH_FRAMES)]
    finally:
        sim.close()
    cam = sc.camera
    return calibrate(depth, Intrinsics.from_k(cam.width, cam.height, cam.K.ravel()),
                     np.array([a for a, _ in imu]), np.array([g for _, g in imu]))


def main() -> int:
    rows = []
    for k, (h, p, r) in enumerate(mounts()):
        cal = measure(scenario(h, p, r, seed=k + 1))
        rows.append({"mount": k + 1, "height_m": h, "pitch_deg": p, "roll_deg": r,
                     "cal_height_m": cal.height_m, "imu_pitch_deg": cal.imu.pitch_deg, "imu_roll_deg": cal.imu.roll_deg,
                     "ground_pitch_deg": cal.ground.pitch_deg, "ground_roll_deg": cal.ground.roll_deg,
                     "tilt_deg": cal.tilt_deg, "inlier_share": cal.plane.inlier_share, "points": cal.plane.points})
        print(f"{k + 1}/{MOUNTS}: {h:.3f} m {p:.2f}° {r:.2f}° -> {cal.height_m:.3f} m {cal.imu.pitch_deg:.2f}° "
              f"{cal.imu.roll_deg:.2f}°", file=sys.stderr, flush=True)
    errs = {
        "height (cm)": [100 * (x["cal_height_m"] - x["height_m"]) for x in rows],
        "pitch, IMU (°)": [x["imu_pitch_deg"] - x["pitch_deg"] for x in rows],
        "roll, IMU (°)": [x["imu_roll_deg"] - x["roll_deg"] for x in rows],
        "pitch, ground plane (°)": [x["ground_pitch_deg"] - x["pitch_deg"] for x in rows],
        "roll, ground plane (°)": [x["ground_roll_deg"] - x["roll_deg"] for x in rows],
    }
    summary = {k: {"max_abs": float(np.max(np.abs(v))), "rms": float(math.sqrt(np.mean(np.square(v)))),
                   "mean": float(np.mean(v))} for k, v in errs.items()}
    (HERE / "mounts.json").write_text(json.dumps({"rows": rows, "errors": summary}, indent=1))
    lines = [f"# croprow calibrate on {MOUNTS} random simulated mounts",
             "",
             f"Made by `python docs/results/calibration/mounts.py` (seed {SEED}): the default field (field.seed = "
             f"mount number), a standing robot, {IMU_SAMPLES} IMU samples and {DEPTH_FRAMES} rendered aligned depth "
             "frames (croprow_sim.d435i: z² stereo noise, holes, 6 m range; IMU noise and per-axis biases of "
             "0.02 m/s² and 0.005 rad/s), `croprow_perception.ground.calibration.calibrate` with its defaults.",
             "",
             "| error | max \\|e\\| | RMS | mean |", "|---|---|---|---|"]
    lines += [f"| {k} | {s['max_abs']:.3f} | {s['rms']:.3f} | {s['mean']:+.3f} |" for k, s in summary.items()]
    lines += ["", "| # | height (m) | pitch (°) | roll (°) | calibrated height (m) | IMU pitch (°) | IMU roll (°) | "
              "ground pitch (°) | ground roll (°) | Δh (cm) | Δpitch IMU (°) | Δroll IMU (°) | plane inliers |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for x in rows:
        lines.append(f"| {x['mount']} | {x['height_m']:.3f} | {x['pitch_deg']:.2f} | {x['roll_deg']:.2f} | "
                     f"{x['cal_height_m']:.3f} | {x['imu_pitch_deg']:.2f} | {x['imu_roll_deg']:.2f} | "
                     f"{x['ground_pitch_deg']:.2f} | {x['ground_roll_deg']:.2f} | "
                     f"{100 * (x['cal_height_m'] - x['height_m']):+.2f} | {x['imu_pitch_deg'] - x['pitch_deg']:+.3f} | "
                     f"{x['imu_roll_deg'] - x['roll_deg']:+.3f} | {x['inlier_share']:.0%} |")
    (HERE / "mounts.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines[:12]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
