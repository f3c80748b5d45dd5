"""Visual-servoing trial metrics (paper sec. 5.3); pure numpy."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class TrialTrace:
    """Per-frame ground truth of one trial."""

    initial_heading_deg: float
    heading_deg: np.ndarray  # heading error per frame
    lateral_m: np.ndarray  # lateral error per frame
    found: np.ndarray  # perception found a row in that frame

    def metrics(self, settle_deg: float = 2.0, departure_m: float = 0.3) -> dict:
        h, lat = np.abs(self.heading_deg), np.abs(self.lateral_m)
        inside = np.nonzero(h <= settle_deg)[0]
        settling = int(inside[0]) if inside.size else None
        sign = math.copysign(1.0, self.initial_heading_deg) if self.initial_heading_deg else 0.0
        overshoot = float(max(0.0, (-sign * self.heading_deg).max())) if sign and self.heading_deg.size else 0.0
        return {
            "initial_heading_deg": self.initial_heading_deg,
            "frames": int(h.size),
            "mean_abs_dtheta_deg": float(h.mean()) if h.size else math.nan,
            "mean_abs_lateral_cm": float(lat.mean() * 100) if lat.size else math.nan,
            "max_abs_lateral_cm": float(lat.max() * 100) if lat.size else math.nan,
            "settling_frames": settling,
            "overshoot_deg": overshoot,
            "departed": bool((lat > departure_m).any()),
            "detection_rate": float(self.found.mean()) if self.found.size else math.nan,
        }


def summarise_trials(per_trial: list[dict]) -> dict:
    """Means over trials in the keys the experiment reports."""
    settle = [m["settling_frames"] for m in per_trial if m["settling_frames"] is not None]
    return {
        "trials": len(per_trial),
        "mean_abs_dtheta_deg": float(np.mean([m["mean_abs_dtheta_deg"] for m in per_trial])),
        "mean_abs_lateral_cm": float(np.mean([m["mean_abs_lateral_cm"] for m in per_trial])),
        "mean_settling_frames": float(np.mean(settle)) if settle else None,
        "never_settled": len(per_trial) - len(settle),
        "mean_overshoot_deg": float(np.mean([m["overshoot_deg"] for m in per_trial])),
        "departures": int(sum(m["departed"] for m in per_trial)),
        "detection_rate": float(np.mean([m["detection_rate"] for m in per_trial])),
    }


def trial_headings(n: int, max_deg: float = 20.0) -> list[float]:
    """n start headings, half positive and half negative, evenly spread over (0, max_deg]."""
    half = n // 2
    mags = np.linspace(max_deg / max(half, 1), max_deg, max(half, 1))
    out = []
    for m in mags[:half]:
        out += [float(m), float(-m)]
    if n % 2:
        out.append(float(max_deg / 2))
    return out
