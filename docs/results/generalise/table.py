"""The README's tables from the eval folders beside this script (python docs/results/generalise/table.py [final])."""
import json
import math
import sys
from pathlib import Path

from croprow_perception.evaluation.metrics import TAIL_LX2_PX, TAIL_THETA_DEG

HERE = Path(__file__).parent / (sys.argv[1] if len(sys.argv) > 1 else "")
SETS = {"val": "CRDLD validation (47 whole frames)", "sim_nominal_hard": "renders, nominal mount, hard field",
        "sim_vary": "renders, varied field and mount",
        "sim_vary_roll_wide": "renders, varied mount + roll 4°, 80°×50° lens"}


def fmt(x, d=2):
    return "–" if x is None else f"{x:.{d}f}"


def off(rec):
    return rec["dtheta_deg"] is None or rec["dtheta_deg"] > TAIL_THETA_DEG or rec["dlx2_px"] > TAIL_LX2_PX


def per_image(folder):
    return {r["image"]: r for r in map(json.loads, (folder / "per_image.jsonl").read_text().splitlines())}


def sign_test(a, b):
    """Two-sided exact binomial p of a vs b discordant frames."""
    n = a + b
    return 1.0 if n == 0 else min(1.0, 2 * sum(math.comb(n, k) for k in range(min(a, b) + 1)) / 2 ** n)


print("| frames | geometry | Δθ mean / median / p95 (°) | ΔLx2 mean / median / p95 (px@512) | detected | off row |")
print("|---|---|---|---|---|---|")
for s, name in SETS.items():
    for m in ("mild", "camera"):
        o = json.loads((HERE / f"{m}_{s}" / "eval.json").read_text())["overall"]
        print(f"| {name} | {m} | {fmt(o['dtheta_mean_deg'])} / {fmt(o['dtheta_median_deg'])} / "
              f"{fmt(o['dtheta_p95_deg'])} | {fmt(o['dlx2_mean_px'], 1)} / {fmt(o['dlx2_median_px'], 1)} / "
              f"{fmt(o['dlx2_p95_px'], 1)} | {100 * o['detection_rate']:.1f} % | "
              f"{o['off_row']} of {o['images']} ({100 * o['off_row_share']:.1f} %) |")
print()
print("| frames | camera − mild: Δθ (°), 95 % interval | ΔLx2 (px), 95 % interval | Δθ smaller / larger "
      "| off row only with mild / only with camera (sign test p) |")
print("|---|---|---|---|---|")
for s, name in SETS.items():
    b = json.loads((HERE / f"camera_{s}" / "eval.json").read_text())["baseline"]
    mild, cam = per_image(HERE / f"mild_{s}"), per_image(HERE / f"camera_{s}")
    only_mild = sum(off(mild[k]) and not off(cam[k]) for k in mild)
    only_cam = sum(off(cam[k]) and not off(mild[k]) for k in mild)
    lo, hi = b["dtheta_diff_interval_deg"]
    lo2, hi2 = b["dlx2_diff_interval_px"]
    print(f"| {name} | {b['dtheta_diff_deg']:+.2f} ({lo:+.2f} … {hi:+.2f}) | {b['dlx2_diff_px']:+.1f} "
          f"({lo2:+.1f} … {hi2:+.1f}) | {b['dtheta_better']} / {b['dtheta_worse']} | {only_mild} / {only_cam} "
          f"(p {sign_test(only_mild, only_cam):.2f}) |")
