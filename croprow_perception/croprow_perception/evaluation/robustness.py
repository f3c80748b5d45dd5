"""``croprow robustness``: the paper's metrics on a labelled folder under image corruptions, each paired
image by image with the clean frames — where perception degrades before a field shows it."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np

from croprow_msgs_py.errors import DataError

from .corruptions import Corruption
from .evaluate import detector_line, labelled_frames
from .metrics import LineError, fmt, line_error, paired_difference, report_block, span, summarise

EXAMPLE_WIDTH = 256  # each tile of examples.jpg


def _errors(detector, data: Path, corrupt, progress: bool = False, keep: set[str] | None = None,
            upright_only: bool = False) -> tuple[list[LineError], tuple | None]:
    """Each frame's error under ``corrupt`` (None: as it is), and the first frame's view and lines. The
    frames are read again for each condition: a folder of thousands of camera frames does not fit in memory."""
    errors, first = [], None
    for img_p, rgb, truth in labelled_frames(data, progress, desc="clean", keep=keep, upright_only=upright_only):
        view = rgb if corrupt is None else corrupt(rgb)
        line = detector.detect(view).line
        errors.append(line_error(img_p.stem, line, truth))
        if first is None:
            first = (view, line, truth)
    return errors, first


def evaluate_robustness(data: Path, out: Path, detector, corruptions: list[Corruption], progress: bool = True,
                        block: int | None = None, keep: set[str] | None = None, upright_only: bool = False) -> dict:
    """Detect on ``data``'s frames as they are and under each corruption; write robustness.md / .json /
    .png and examples.jpg (one frame under each) to ``out``. Intervals: the bootstrap of
    ``metrics.summarise``, in blocks of ``block`` frames (None: chosen from the clean errors)."""
    from tqdm import tqdm

    clean, first = _errors(detector, data, None, progress, keep, upright_only)
    if not clean:
        raise DataError(f"{data}: no labelled images to evaluate")
    out.mkdir(parents=True, exist_ok=True)
    block = report_block(clean) if block is None else block
    baseline = {e.name: (e.dtheta_deg, e.dlx2_px) if e.detected else None for e in clean}
    rows = {"clean": summarise(clean, block=block)}
    examples = [("clean", *first)]
    for c in tqdm(corruptions, desc="robustness", unit="condition", disable=not progress, file=sys.stderr):
        errors, view = _errors(detector, data, c, keep=keep, upright_only=upright_only)
        rows[c.spec] = summarise(errors, block=block) | {"against_clean": paired_difference(errors, baseline,
                                                                                            block=block)}
        examples.append((c.spec, *view))
    about = detector.describe()
    md = _markdown(data, rows, block) + "\n" + detector_line(about)
    (out / "robustness.md").write_text(md)
    (out / "robustness.json").write_text(json.dumps({"data": str(data), "detector": about, "block": block,
                                                     "conditions": rows}, indent=1))
    _plot(out / "robustness.png", rows)
    _examples(out / "examples.jpg", examples)
    return {"conditions": rows, "block": block, "markdown": md}


def _markdown(data: Path, rows: dict, block: int) -> str:
    md = (f"# croprow robustness — {'/'.join(Path(data).resolve().parts[-3:])}\n\n"
          "| condition | detected | Δθ mean (°) | 95 % interval | ΔLx2 mean (px@512) | Δθ against clean (°), "
          "95 % interval |\n|---|---|---|---|---|---|\n")
    for name, r in rows.items():
        d = r.get("against_clean") or {}
        paired = ""
        if d.get("images"):
            lo, hi = d["dtheta_diff_interval_deg"]
            paired = f"{d['dtheta_diff_deg']:+.2f} ({lo:+.2f} … {hi:+.2f})"
        elif d:
            paired = "–"
        md += (f"| {name} | {100 * r['detection_rate']:.1f} % | {fmt(r['dtheta_mean_deg'])} | "
               f"{span(r['dtheta_interval_deg'])} | {fmt(r['dlx2_mean_px'])} | {paired} |\n")
    return md + (f"\nAgainst clean: the same frames paired, over those both detected (a condition that loses "
                 f"frames is scored on fewer); intervals from the bootstrap in runs of {block} consecutive frames. "
                 "Sizes in px of a 512 px wide frame; `croprow robustness --help` lists the conditions.\n")


def _plot(path: Path, rows: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(rows)
    means = [rows[n]["dtheta_mean_deg"] for n in names]
    fig, ax = plt.subplots(figsize=(7, 0.32 * len(names) + 1.2))
    y = np.arange(len(names))[::-1]
    for yi, n, m in zip(y, names, means):
        if m is None:
            ax.text(0.02, yi, "nothing detected", va="center", fontsize=8, transform=ax.get_yaxis_transform())
            continue
        lo, hi = rows[n]["dtheta_interval_deg"]
        ax.barh(yi, m, color="tab:green" if n == "clean" else "tab:orange")
        ax.errorbar(m, yi, xerr=[[m - lo], [hi - m]], color="k", capsize=3)
        ax.text(hi, yi, f"  {m:.2f}° ({100 * rows[n]['detection_rate']:.0f} %)", va="center", fontsize=7)
    ax.set_yticks(y, names, fontsize=8)
    ax.set_xlabel("mean Δθ (°), 95 % interval; detection rate")
    ax.axvline(rows["clean"]["dtheta_mean_deg"] or 0, color="tab:green", lw=0.8, ls="--")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _examples(path: Path, examples: list) -> None:
    """The first frame under each condition, the detected line red and the label's blue."""
    tiles = []
    for name, view, line, truth in examples:
        h, w = view.shape[:2]
        s = EXAMPLE_WIDTH / w
        tile = cv2.resize(view, (EXAMPLE_WIDTH, max(1, int(round(h * s)))), interpolation=cv2.INTER_AREA)
        for ln, colour in ((truth, (0, 0, 255)), (line, (255, 0, 0))):
            if ln is not None:
                th = tile.shape[0] - 1
                cv2.line(tile, (int(ln.lx1 * s), 0), (int(ln.lx2 * s), th), colour, 2)
        for colour, thick in (((0, 0, 0), 3), ((255, 255, 255), 1)):  # outlined: legible on sky and soil
            cv2.putText(tile, name, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, thick, cv2.LINE_AA)
        tiles.append(tile)
    cols = 4
    blank = np.zeros_like(tiles[0])
    tiles += [blank] * (-len(tiles) % cols)
    grid = np.vstack([np.hstack(tiles[i:i + cols]) for i in range(0, len(tiles), cols)])
    cv2.imwrite(str(path), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 85])  # photographs
