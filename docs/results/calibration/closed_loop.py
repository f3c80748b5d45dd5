"""Closed loop with the calibrated camera parameters vs the true ones (and the typed-in defaults).

For a few of mounts.py's random mounts: calibrate on the standing robot (rendered depth + IMU), then
the servoing trials (``croprow experiment servoing``'s runner, full node graph) with perception given
(a) the mount's true camera.height_m / camera.pitch_deg, (b) the calibrated ones, (c) none (the defaults
0.9 m / −25°). The same start headings in every condition, so trials pair up.

Run from the repository root:  python docs/results/calibration/closed_loop.py [--mounts 3] [--trials 2]
Writes docs/results/calibration/closed_loop.md and closed_loop.json next to this file.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from mounts import measure, mounts, scenario  # noqa: E402

from croprow_bringup.experiment import run_servoing  # noqa: E402
from croprow_perception.ground.calibration import mount_params  # noqa: E402

ROW = ["field.row_length=3.0", "field.row_count=9"]
NEAR_CLIP_M = 1.0  # MuJoCo's near plane is 0.05 x the model's extent (18.7 m here: 0.93 m) from the camera


def bottom_z(height: float, pitch_deg: float, vfov_deg: float = 42.0) -> float:
    """z-depth of the ground at the image's bottom edge; nearer than the near plane it is not drawn, and the
    colour image's near rows (the ones perception trusts most) would show the sky colour."""
    a = math.radians(-pitch_deg + vfov_deg / 2)
    return height / math.sin(a) * math.cos(math.radians(vfov_deg / 2))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mounts", type=int, default=3)
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--max-heading", type=float, default=10.0)
    args = ap.parse_args()
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        chosen = [(k, m) for k, m in enumerate(mounts()) if bottom_z(m[0], m[1]) > NEAR_CLIP_M][:args.mounts]
        for k, (h, p, r) in chosen:
            sc = scenario(h, p, r, seed=k + 1)
            cal = mount_params(measure(sc))
            overrides = [f"camera.mount_height={h}", f"camera.pitch_deg={p}", f"camera.roll_deg={r}",
                         f"field.seed={k + 1}", *ROW]
            conditions = [("true", h, p), ("calibrated", cal.height, cal.pitch_deg), ("defaults", None, None)]
            for name, ch, cp in conditions:
                perception = [] if ch is None else ["-p", f"camera.height_m:={ch}", "-p", f"camera.pitch_deg:={cp}"]
                out = Path(tmp) / f"mount{k + 1}_{name}"
                print(f"mount {k + 1} ({h:.3f} m, {p:.2f}°, roll {r:.2f}°), {name}: {perception or 'defaults'}",
                      file=sys.stderr, flush=True)
                summary = run_servoing(args.trials, None, out, args.max_heading, perception_args=perception,
                                       overrides=overrides, progress=False)
                trials = json.loads((out / "trials.json").read_text())
                results.append({"mount": k + 1, "true_height_m": h, "true_pitch_deg": p, "roll_deg": r,
                                "condition": name, "camera_height_m": ch if ch is not None else 0.9,
                                "camera_pitch_deg": cp if cp is not None else -25.0, **summary,
                                "per_trial_lateral_cm": [t["mean_abs_lateral_cm"] for t in trials],
                                "per_trial_dtheta_deg": [t["mean_abs_dtheta_deg"] for t in trials],
                                "max_abs_lateral_cm": max(t["max_abs_lateral_cm"] for t in trials)})
                (HERE / "closed_loop.json").write_text(json.dumps(results, indent=1))
    lines = ["# Closed loop: calibrated vs true camera parameters", "",
             f"Made by `python docs/results/calibration/closed_loop.py --mounts {args.mounts} --trials {args.trials}` "
             f"(start headings ±{args.max_heading:g}°, {ROW[0].split('=')[1]} m rows, the default field; perception "
             "given the camera parameters shown, the sim's camera on the true mount incl. its roll). "
             "Mounts: the first of mounts.py's whose image bottom lies beyond the renderer's near plane.", "",
             "| mount (true h, pitch, roll) | perception's camera.* | mean \\|Δθ\\| (°) | mean \\|ΔL\\| (cm) | "
             "max \\|ΔL\\| (cm) | departures | detection |", "|---|---|---|---|---|---|---|"]
    for x in results:
        lines.append(f"| {x['mount']} ({x['true_height_m']:.3f} m, {x['true_pitch_deg']:.2f}°, {x['roll_deg']:.2f}°) "
                     f"| {x['condition']}: {x['camera_height_m']:.3f} m, {x['camera_pitch_deg']:.2f}° | "
                     f"{x['mean_abs_dtheta_deg']:.2f} | {x['mean_abs_lateral_cm']:.2f} | {x['max_abs_lateral_cm']:.1f} "
                     f"| {x['departures']} | {100 * x['detection_rate']:.0f} % |")
    lines += ["", "Paired by trial (same mount, same start heading), calibrated − true and defaults − true:", "",
              "| difference | mean Δ of mean \\|ΔL\\| (cm) | mean Δ of mean \\|Δθ\\| (°) | trials |",
              "|---|---|---|---|"]
    for cond in ("calibrated", "defaults"):
        dl, dt = [], []
        for m in sorted({x["mount"] for x in results}):
            ref = next(x for x in results if x["mount"] == m and x["condition"] == "true")
            got = next(x for x in results if x["mount"] == m and x["condition"] == cond)
            dl += list(np.subtract(got["per_trial_lateral_cm"], ref["per_trial_lateral_cm"]))
            dt += list(np.subtract(got["per_trial_dtheta_deg"], ref["per_trial_dtheta_deg"]))
        lines.append(f"| {cond} − true | {np.mean(dl):+.2f} (range {min(dl):+.2f}…{max(dl):+.2f}) | "
                     f"{np.mean(dt):+.2f} (range {min(dt):+.2f}…{max(dt):+.2f}) | {len(dl)} |")
    (HERE / "closed_loop.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
