"""``croprow experiment sweep``: the servoing trials over a grid of field conditions → table + plot.

One factor at a time around the base scenario, each point a full ``experiment servoing`` run (real
node graph). The default grid covers what a field throws at the robot: curvature both ways up to a
20 m radius, row spacing 0.45–0.75 m, plants 2–15 cm tall, weeds up to 20 per m², gaps of up to a
fifth of the plants.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

# (label, scenario overrides); a gap start removes gap_length / plant_spacing ≈ 3.75 plants, so
# gap_probability 0.067 leaves out 0.067·3.75 / (1 + 0.067·3.75) = 20 % of the plants
DEFAULT_GRID: list[tuple[str, list[str]]] = [
    ("curvature −0.05", ["field.curvature=-0.05"]),
    ("curvature −0.025", ["field.curvature=-0.025"]),
    ("straight", []),
    ("curvature +0.025", ["field.curvature=0.025"]),
    ("curvature +0.05", ["field.curvature=0.05"]),
    ("spacing 0.45 m", ["field.row_spacing=0.45"]),
    ("spacing 0.75 m", ["field.row_spacing=0.75"]),
    ("plants 2 cm", ["field.plant_height=0.02", "field.plant_height_spread=0.01", "field.leaf_length=0.04"]),
    ("plants 15 cm", ["field.plant_height=0.15", "field.plant_height_spread=0.04", "field.leaf_length=0.2"]),
    ("weeds 20/m²", ["field.weed_density=20"]),
    ("gaps 20 %", ["field.gap_probability=0.067", "field.gap_length=0.6"]),
]


def parse_point(text: str) -> tuple[str, list[str]]:
    """'label: section.key=value; …' (or just the overrides) → (label, overrides)."""
    label, sep, rest = text.partition(":")
    if not sep or "=" in label:
        label, rest = text, text
    return label.strip(), [x.strip() for x in rest.split(";") if x.strip()]


def _plot(path: Path, rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True)
    x = np.arange(len(rows))
    for ax, key, limit, name in ((axes[0], "mean_abs_lateral_cm", 3.0, "mean |ΔL| (cm)"),
                                 (axes[1], "mean_abs_dtheta_deg", 2.0, "mean |Δθ| (deg)")):
        vals = [r[key] for r in rows]
        colours = ["tab:red" if r["departures"] else "tab:green" for r in rows]
        ax.bar(x, vals, color=colours)
        ax.axhline(limit, color="k", ls="--", lw=0.8, label=f"target ≤ {limit:g}")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3, axis="y")
        ax.legend(loc="upper right")
    axes[1].set_xticks(x, [r["point"] for r in rows], rotation=35, ha="right", fontsize=8)
    axes[0].set_title("servoing sweep over field conditions (red: a row departure)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def markdown(rows: list[dict], trials: int) -> str:
    out = (f"| field ({trials} trials each) | mean \\|Δθ\\| (°) | mean \\|ΔL\\| (cm) | max \\|ΔL\\| (cm) | "
           "settling (frames) | departures | detection |\n|---|---|---|---|---|---|---|\n")
    for r in rows:
        settle = "–" if r["mean_settling_frames"] is None else f"{r['mean_settling_frames']:.1f}"
        out += (f"| {r['point']} | {r['mean_abs_dtheta_deg']:.2f} | {r['mean_abs_lateral_cm']:.2f} | "
                f"{r['max_abs_lateral_cm']:.1f} | {settle} | {r['departures']} | {100 * r['detection_rate']:.0f} % |\n")
    return out


def run_sweep(points: list[tuple[str, list[str]]], trials: int, out: Path, scenario: str | None = None,
              node_args: list[str] | None = None, log=sys.stderr) -> list[dict]:
    """Run every point; writes OUT/sweep.json, sweep.md, sweep.png and one folder per point."""
    from .experiment import run_servoing

    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    for k, (label, overrides) in enumerate(points):
        print(f"[{k + 1}/{len(points)}] {label}: {'; '.join(overrides) or 'base scenario'}", file=log, flush=True)
        summary = run_servoing(trials, scenario, out / f"point{k:02d}", controller_args=node_args,
                               perception_args=node_args, overrides=overrides, log=log)
        trials_json = json.loads((out / f"point{k:02d}" / "trials.json").read_text())
        rows.append({"point": label, "overrides": overrides, **summary,
                     "max_abs_lateral_cm": max(t["max_abs_lateral_cm"] for t in trials_json)})
        (out / "sweep.json").write_text(json.dumps(rows, indent=1))
    (out / "sweep.md").write_text(markdown(rows, trials))
    _plot(out / "sweep.png", rows)
    return rows
