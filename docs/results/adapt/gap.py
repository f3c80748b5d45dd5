"""``croprow adapt`` on a field whose crop looks unlike the training frames: the default model scored before
and after adapting, on labelled renders the adaptation never saw. Writes gap.md and gap.json beside this file.

    python docs/results/adapt/gap.py --work runs/adapt_gap      # from the repository root

The look (reddish-brown leaves, ``field.leaf_color=[0.45,0.28,0.18]``) was chosen before adapting, on 60
renders of another seed (201), by the default model's score alone: of five looks tried there (red, reddish-
brown, bronze, yellow on dark soil, dark green on sand) the reddish-brown and red crops were the two the model
scored clearly worse on than on ordinary renders, and the red one left 5 % of the frames a confident line
(too few to self-train on), the reddish-brown 23 %.
The adaptation runs with croprow adapt's default settings, and again with ``--rounds 3``: that variant was
tried after the one-round model's scores were seen, and one and three rounds were compared only on 60 labelled
renders of seed 201 (``look_val``), not on the scored set. Its frames (seed 301) are used as images only;
the labelled frames that score it (seed 302) are rendered apart, and the same seed without the look gives the
ordinary renders of the same poses and fields.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
LOOK = "field.leaf_color=[0.45,0.28,0.18]"
RENDER = ["--vary", "--set", "field.row_extension=0"]
CROPROW = [sys.executable, "-m", "croprow_bringup.cli"]


def croprow(*args, log: Path) -> None:
    with log.open("a") as f:
        r = subprocess.run([*CROPROW, *map(str, args)], stdout=f, stderr=f)
    if r.returncode:
        sys.exit(f"croprow: {' '.join(map(str, args))} failed (exit {r.returncode}); see {log}")


def errors(folder: Path) -> dict:
    """Δθ / ΔLx2 mean, median, p95 and the shares above 5° / 25 px (a missed frame counts above both)."""
    rows = [json.loads(line) for line in (folder / "per_image.jsonl").read_text().splitlines() if line.strip()]
    th = np.array([np.inf if r["dtheta_deg"] is None else r["dtheta_deg"] for r in rows])
    lx = np.array([np.inf if r["dlx2_px"] is None else r["dlx2_px"] for r in rows])
    conf = np.array([r["confidence"] or 0.0 for r in rows])
    found = np.isfinite(th)

    def stats(x: np.ndarray) -> dict:
        f = x[np.isfinite(x)]
        return {"mean": round(float(f.mean()), 3), "median": round(float(np.median(f)), 3),
                "p95": round(float(np.percentile(f, 95)), 3)}

    return {"frames": len(rows), "detected": int(found.sum()), "dtheta_deg": stats(th), "dlx2_px": stats(lx),
            "share_dtheta_over_5": round(float((th > 5).mean()), 4),
            "share_dlx2_over_25": round(float((lx > 25).mean()), 4),
            "share_off_row": round(float(((th > 5) | (lx > 25)).mean()), 4),
            "mean_confidence": round(float(conf.mean()), 4)}


MODELS = {"adapted": [], "adapted_3rounds": ["--rounds", 3]}  # croprow adapt's flags beyond the defaults
SCORED = {"look_val": "reddish-brown, seed 201 (choice of rounds)", "look_scored": "reddish-brown crop",
          "ordinary_scored": "ordinary (green)"}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, default=Path("runs/adapt_gap"), help="renders, models and eval folders")
    ap.add_argument("--n", type=int, default=150, help="renders in each set")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    w = args.work
    w.mkdir(parents=True, exist_ok=True)
    log = w / "gap.log"
    sets = {"adapt_frames": (301, args.n, [LOOK]), "look_val": (201, 60, [LOOK]),
            "look_scored": (302, args.n, [LOOK]), "ordinary_scored": (302, args.n, [])}
    for name, (seed, n, looks) in sets.items():
        if not (w / name / "image").is_dir():
            croprow("sim", "dataset", "--frames", n, "--seed", seed, *RENDER,
                    *[a for s in looks for a in ("--set", s)], "--out", w / name, log=log)
    for name, flags in MODELS.items():
        if not (w / f"{name}.pt").is_file():
            croprow("adapt", w / "adapt_frames" / "image", "--out-file", w / f"{name}.pt", *flags,
                    "--threads", args.threads, log=log)
    evals = {}
    for data in SCORED:
        for label in ("default", *MODELS):
            out = w / f"eval_{data}_{label}"
            extra = [] if label == "default" else ["--model", w / f"{label}.pt",
                                                   "--baseline", w / f"eval_{data}_default"]
            if not (out / "per_image.jsonl").is_file():
                croprow("eval", "--data", w / data, "--threads", args.threads, "--out", out, *extra, log=log)
            evals[f"{data}/{label}"] = errors(out)
            if extra:
                paired = json.loads((out / "eval.json").read_text())["baseline"]
                paired["baseline"] = Path(paired["baseline"]).name  # the folder under --work
                evals[f"{data}/{label}"]["paired_to_default"] = paired
    adapt = {}
    for name, flags in MODELS.items():
        rep = json.loads((w / f"{name}.adapt.json").read_text())
        adapt[name] = {"flags": flags, **{k: rep[k] for k in ("frames_read", "settings", "before", "after", "rounds",
                                                              "seconds")}}
    result = {"look": LOOK, "render": RENDER, "sets": {k: {"seed": v[0], "n": v[1], "look": bool(v[2])}
                                                       for k, v in sets.items()},
              "adapt": adapt, "scores": evals}
    (HERE / "gap.json").write_text(json.dumps(result, indent=1) + "\n")
    (HERE / "gap.md").write_text(markdown(result))
    print(HERE / "gap.md")
    return 0


def markdown(res: dict) -> str:
    s, n = res["scores"], res["sets"]["look_scored"]["n"]
    render = " ".join(res["render"])
    lines = [
        "# croprow adapt on a crop unlike the training frames", "",
        "Made by `python docs/results/adapt/gap.py --work WORK` ([gap.py](gap.py); figures in [gap.json](gap.json)). "
        f"Renders: `croprow sim dataset --frames N {render} --set {res['look']} --seed S`, a reddish-brown crop on the "
        f"ordinary soil. Adapted on the images of seed 301 (N = {n}, their labels unused); the number of rounds "
        "chosen on seed 201 (N = 60); scored on seed 302 (N = "
        f"{n}). \"Ordinary\" is seed 302 without the look (the same poses and fields, green leaves).", "",
        "| on the adaptation frames (no labels) | default | " + " | ".join(
            f"`croprow adapt WORK/adapt_frames/image {' '.join(map(str, a['flags']))}`".replace(" `", "`")
            for a in res["adapt"].values()) + " |", "|---|---|" + "---|" * len(res["adapt"])]
    first = next(iter(res["adapt"].values()))
    rows = [("mean line confidence (every frame, none = 0)", "mean_confidence_all", ".3f"),
            ("share agreeing with the mirror image", "mirror_agreement", ".3f"),
            ("frames that would be pseudo-labels", "pseudo_labels", "d")]
    for title, key, fmt in rows:
        lines.append(f"| {title} | {format(first['before'][key], fmt)} | "
                     + " | ".join(format(a["after"][key], fmt) for a in res["adapt"].values()) + " |")
    lines.append("| pseudo-labels by round | – | " + " | ".join(
        ", ".join(str(r["pseudo_labels"]) for r in a["rounds"]) for a in res["adapt"].values()) + " |")
    lines.append("| seconds on one thread | – | " + " | ".join(f"{a['seconds']:.0f}" for a in res["adapt"].values())
                 + " |")
    refused = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in first["before"]["refused"].items())
    lines += ["", f"Of the {first['frames_read']} frames the default refused as pseudo-labels: {refused}.", "",
              "Scored against the labels of held-out renders (`croprow eval --data DIR [--model WORK/NAME.pt]`; "
              "a miss counts above both limits):", "",
              "| frames | model | detected | Δθ mean / median / p95 (°) | ΔLx2 mean / median / p95 (px at 512) | "
              "> 5° | > 25 px | either | mean confidence |", "|---|---|---|---|---|---|---|---|---|"]
    for data, title in SCORED.items():
        for label in ("default", *res["adapt"]):
            e = s[f"{data}/{label}"]
            t, x = e["dtheta_deg"], e["dlx2_px"]
            lines.append(f"| {title} | {label} | {e['detected']}/{e['frames']} | {t['mean']:.2f} / {t['median']:.2f} / "
                         f"{t['p95']:.2f} | {x['mean']:.1f} / {x['median']:.1f} / {x['p95']:.1f} | "
                         f"{e['share_dtheta_over_5']:.1%} | {e['share_dlx2_over_25']:.1%} | {e['share_off_row']:.1%} | "
                         f"{e['mean_confidence']:.3f} |")
    lines += ["", "An adapted model minus the default, frame by frame on the frames both detected (`croprow eval "
              "--model WORK/NAME.pt --baseline DEFAULT_EVAL`, paired block bootstrap, 95 %):", "",
              "| frames | model | both detected | Δθ difference (°) | ΔLx2 difference (px) | Δθ smaller / larger |",
              "|---|---|---|---|---|---|"]
    for data, title in SCORED.items():
        for label in res["adapt"]:
            d = s[f"{data}/{label}"]["paired_to_default"]
            (t0, t1), (x0, x1) = d["dtheta_diff_interval_deg"], d["dlx2_diff_interval_px"]
            lines.append(f"| {title} | {label} | {d['images']} | {d['dtheta_diff_deg']:+.2f} ({t0:+.2f} … {t1:+.2f}) | "
                         f"{d['dlx2_diff_px']:+.1f} ({x0:+.1f} … {x1:+.1f}) | {d['dtheta_better']} / "
                         f"{d['dtheta_worse']} |")
    lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
