"""``croprow adapt`` on a field whose crop looks unlike the training frames: the default model scored before
and after adapting, on labelled renders the adaptation never saw. Writes gap.md and gap.json beside this file.

    python docs/results/adapt/gap.py --work runs/adapt_gap      # from the repository root

The look (reddish-brown leaves, ``field.leaf_color=[0.45,0.28,0.18]``) was chosen before adapting, on 60
renders of another seed (201), by the default model's score alone: of five looks tried there (red, reddish-
brown, bronze, yellow on dark soil, dark green on sand) the reddish-brown and red crops were the two the model
scored clearly worse on than on ordinary renders, and the red one left 5 % of the frames a confident line
(too few to self-train on), the reddish-brown 23 %.
The adaptation runs with croprow adapt's default settings. Its frames (seed 301) are used as images only;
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
CROPROW = [sys.executable, "-m", "croprow_msgs_py.cli"]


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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, default=Path("runs/adapt_gap"), help="renders, models and eval folders")
    ap.add_argument("--n", type=int, default=150, help="renders in each set")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    w = args.work
    w.mkdir(parents=True, exist_ok=True)
    log = w / "gap.log"
    sets = {"adapt_frames": (301, [LOOK]), "look_scored": (302, [LOOK]), "ordinary_scored": (302, [])}
    for name, (seed, looks) in sets.items():
        if not (w / name / "image").is_dir():
            croprow("sim", "dataset", "--n", args.n, "--seed", seed, *RENDER,
                    *[a for s in looks for a in ("--set", s)], "--out", w / name, log=log)
    model = w / "adapted.pt"
    if not model.is_file():
        croprow("adapt", w / "adapt_frames" / "image", "--out", model, "--threads", args.threads, log=log)
    evals = {}
    for data in ("look_scored", "ordinary_scored"):
        for label, m in (("default", None), ("adapted", model)):
            out = w / f"eval_{data}_{label}"
            extra = ["--model", m, "--baseline", w / f"eval_{data}_default"] if m else []
            if not (out / "per_image.jsonl").is_file():
                croprow("eval", "--data", w / data, "--threads", args.threads, "--out", out, *extra, log=log)
            evals[f"{data}/{label}"] = errors(out)
            if m:
                paired = json.loads((out / "eval.json").read_text())["baseline"]
                paired["baseline"] = Path(paired["baseline"]).name  # the folder under --work
                evals[f"{data}/{label}"]["paired_to_default"] = paired
    rep = json.loads(model.with_suffix(".adapt.json").read_text())
    result = {"look": LOOK, "render": RENDER, "n": args.n, "seeds": {k: v[0] for k, v in sets.items()},
              "adapt": {k: rep[k] for k in ("frames_read", "settings", "before", "after", "rounds", "seconds")},
              "scores": evals}
    (HERE / "gap.json").write_text(json.dumps(result, indent=1) + "\n")
    (HERE / "gap.md").write_text(markdown(result))
    print(HERE / "gap.md")
    return 0


def markdown(res: dict) -> str:
    a, s = res["adapt"], res["scores"]
    b, af = a["before"], a["after"]
    n = res["n"]
    refused = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in b["refused"].items())
    render = " ".join(res["render"])
    lines = [
        "# croprow adapt on a crop unlike the training frames", "",
        "Made by `python docs/results/adapt/gap.py --work WORK` ([gap.py](gap.py); figures in [gap.json](gap.json)). "
        "Renders: "
        f"`croprow sim dataset --n {n} {render} --set {res['look']} --seed S`, a reddish-brown crop on the "
        "ordinary soil. Adapted on the images of seed 301 (their labels unused), scored on seed 302; "
        "\"ordinary\" is seed 302 without the look (the same poses and fields, green leaves).", "",
        f"`croprow adapt WORK/adapt_frames/image --out WORK/adapted.pt` (default settings): {a['frames_read']} frames, "
        f"{a['rounds'][0]['pseudo_labels']} of them pseudo-labels "
        f"(refused: {refused}), "
        f"{a['seconds']:.0f} s on one thread.", "",
        "| on the adaptation frames (no labels) | default | adapted |", "|---|---|---|",
        f"| mean line confidence (frames with a line) | {b['mean_confidence']:.3f} | {af['mean_confidence']:.3f} |",
        f"| mean line confidence (every frame, none = 0) | {b['mean_confidence_all']:.3f} | "
        f"{af['mean_confidence_all']:.3f} |",
        f"| share agreeing with the mirror image | {b['mirror_agreement']:.3f} | {af['mirror_agreement']:.3f} |",
        f"| frames that would be pseudo-labels | {b['pseudo_labels']} | {af['pseudo_labels']} |", "",
        f"Scored against the labels of {n} held-out renders (`croprow eval --data DIR [--model adapted.pt]`; "
        "a miss counts above both limits):", "",
        "| frames | model | detected | Δθ mean / median / p95 (°) | ΔLx2 mean / median / p95 (px at 512) | "
        "> 5° | > 25 px | either | mean confidence |", "|---|---|---|---|---|---|---|---|---|"]
    for data, title in (("look_scored", "reddish-brown crop"), ("ordinary_scored", "ordinary (green)")):
        for label in ("default", "adapted"):
            e = s[f"{data}/{label}"]
            t, x = e["dtheta_deg"], e["dlx2_px"]
            lines.append(f"| {title} | {label} | {e['detected']}/{e['frames']} | {t['mean']:.2f} / {t['median']:.2f} / "
                         f"{t['p95']:.2f} | {x['mean']:.1f} / {x['median']:.1f} / {x['p95']:.1f} | "
                         f"{e['share_dtheta_over_5']:.1%} | {e['share_dlx2_over_25']:.1%} | {e['share_off_row']:.1%} | "
                         f"{e['mean_confidence']:.3f} |")
    lines += ["", "The adapted model minus the default, frame by frame on the frames both detected (`croprow eval "
              "--model adapted.pt --baseline DEFAULT_EVAL`, paired block bootstrap, 95 %):", "",
              "| frames | both detected | Δθ difference (°) | ΔLx2 difference (px) | Δθ smaller / larger |",
              "|---|---|---|---|---|"]
    for data, title in (("look_scored", "reddish-brown crop"), ("ordinary_scored", "ordinary (green)")):
        d = s[f"{data}/adapted"]["paired_to_default"]
        (t0, t1), (x0, x1) = d["dtheta_diff_interval_deg"], d["dlx2_diff_interval_px"]
        lines.append(f"| {title} | {d['images']} | {d['dtheta_diff_deg']:+.2f} ({t0:+.2f} … {t1:+.2f}) | "
                     f"{d['dlx2_diff_px']:+.1f} ({x0:+.1f} … {x1:+.1f}) | {d['dtheta_better']} / {d['dtheta_worse']} |")
    lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
