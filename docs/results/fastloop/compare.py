"""Agreement of the fast loop with the DDS graph on the same field trials: two trials.json of `croprow
experiment field` (one run with --fast) → agreement.md and agreement.json beside this script.

    python docs/results/fastloop/compare.py DDS_DIR FAST_DIR "COMMAND OF THE RUNS" [NAME]

NAME (default agreement) names the files; the columns say DDS and fast, whatever the two runs were.
"""
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def per_trial(m: dict) -> dict:
    passes = m.get("passes", [])
    e = m["entries"][0] if m["entries"] else {}
    stops = m["row_end_stop_errors_m"] + [float("nan")] * 2
    return {"stop1_cm": stops[0] * 100, "stop2_cm": stops[1] * 100,
            "entry_lat_cm": e.get("lateral_cm", float("nan")), "entry_head_deg": e.get("heading_deg", float("nan")),
            "xte_rms_cm": float(np.sqrt(np.mean([p["xte_rms_cm"] ** 2 for p in passes]))) if passes else float("nan"),
            "xte_max_cm": max([p["xte_max_cm"] for p in passes], default=float("nan")),
            "heading_rms_deg": float(np.sqrt(np.mean([p["heading_rms_deg"] ** 2 for p in passes])))
            if passes else float("nan"),
            "rows": m["rows_completed"], "correct_entries": sum(x["correct"] for x in m["entries"]),
            "departed": int(m["departed"])}


def main(dds_dir: str, fast_dir: str, command: str, name: str = "agreement") -> None:
    dds = [per_trial(m) for m in json.loads((Path(dds_dir) / "trials.json").read_text())]
    fast_trials = json.loads((Path(fast_dir) / "trials.json").read_text())
    n = min(len(dds), len(fast_trials))  # the trials both runs drove (the same seeds)
    dds, fast_trials = dds[:n], fast_trials[:n]
    fast = [per_trial(m) for m in fast_trials]
    seeds = [m["overrides"][-1].split("=")[1] for m in fast_trials]
    keys = ["stop1_cm", "stop2_cm", "entry_lat_cm", "entry_head_deg", "xte_rms_cm", "xte_max_cm", "heading_rms_deg"]
    counts = ["rows", "correct_entries", "departed"]
    head = ("| seed | " + " | ".join(f"{k} DDS / fast" for k in keys)
            + " | rows, correct entries, departures DDS / fast |")
    lines = ["# Fast loop vs DDS graph: the same field trials", "", f"`{command}`", "",
             "Each trial: a new field (field.seed below), the robot 0.3 m into the central row, a 2-row serpentine "
             "(one headland turn). stop1/stop2: m past the last plant where the base stopped (cm); entry: errors "
             "1.5 m into the new row; xte: cross-track error of the passes (RMS over the passes' RMS, maximum), "
             "from croprow_sim/field_metrics.py on the robot's true path.", "",
             head, "|" + "---|" * (len(keys) + 2)]
    for s, a, b in zip(seeds, dds, fast):
        cells = [f"{a[k]:.2f} / {b[k]:.2f}" for k in keys]
        cnt = " / ".join(f"{x['rows']}, {x['correct_entries']}, {x['departed']}" for x in (a, b))
        lines.append(f"| {s} | " + " | ".join(cells) + f" | {cnt} |")
    stats = {}
    for k in keys:
        d = np.array([b[k] - a[k] for a, b in zip(dds, fast)], float)
        av, bv = np.array([a[k] for a in dds]), np.array([b[k] for b in fast])
        stats[k] = {"dds_mean": float(np.nanmean(av)), "fast_mean": float(np.nanmean(bv)),
                    "mean_diff": float(np.nanmean(d)), "mean_abs_diff": float(np.nanmean(np.abs(d))),
                    "max_abs_diff": float(np.nanmax(np.abs(d)))}
    for k in counts:
        stats[k] = {"dds": int(sum(a[k] for a in dds)), "fast": int(sum(b[k] for b in fast))}
    lines += ["", "| metric | DDS mean | fast mean | mean difference (fast − DDS) | mean \\|difference\\| | "
              "max \\|difference\\| |", "|---|---|---|---|---|---|"]
    lines += [f"| {k} | {v['dds_mean']:.2f} | {v['fast_mean']:.2f} | {v['mean_diff']:+.2f} | {v['mean_abs_diff']:.2f} "
              f"| {v['max_abs_diff']:.2f} |" for k, v in stats.items() if k in keys]
    lines += ["", "Totals over the trials, DDS / fast: " + "; ".join(f"{k} {stats[k]['dds']} / {stats[k]['fast']}"
                                                                      for k in counts)]
    for label, d in (("first", dds_dir), ("second", fast_dir)):
        fs = json.loads((Path(d) / "summary.json").read_text())
        if "wall_s" in fs:  # the fast loop's runs time themselves (all their trials)
            lines += ["", f"The {label} run: {fs['sim_s']:.0f} s simulated in {fs['wall_s']:.0f} s wall on "
                          f"{fs.get('workers', 2)} workers (real-time factor {fs['real_time_factor']:.2f})."]
    (HERE / f"{name}.md").write_text("\n".join(lines) + "\n")
    (HERE / f"{name}.json").write_text(json.dumps({"command": command, "seeds": seeds, "dds": dds, "fast": fast,
                                                     "stats": stats}, indent=1))
    print("\n".join(lines))


if __name__ == "__main__":
    main(*sys.argv[1:5])
