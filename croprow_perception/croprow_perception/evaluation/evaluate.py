"""``croprow eval``: score central-row detections against label masks and write reports."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np

from croprow_msgs_py.errors import DataError

from ..rowline.tsm import RowLine
from ..segmentation.dataset import list_pairs, read_label, read_rgb
from ..segmentation.splits import UPRIGHT_DEG
from .categories import auto_categories, read_category_csv
from .groundtruth import central_row_from_label
from .metrics import (
    BOOTSTRAP_DRAWS,
    REFERENCE_WIDTH,
    LineError,
    autocorrelation,
    by_category,
    confidence_report,
    line_error,
    markdown_table,
    paired_difference,
    report_block,
    summarise,
)


def _records(path: Path, kind: str, parse) -> dict:
    """{stem: value} from a JSON-lines file, ``parse(record)`` giving (stem, value) for each line; a line
    it cannot read is a DataError naming the file, the line and ``kind``."""
    out: dict = {}
    with open(path) as fh:
        for n, raw in enumerate(fh, 1):
            if not raw.strip():
                continue
            try:
                stem, value = parse(json.loads(raw))
            except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
                raise DataError(f"{path}:{n}: not a {kind} ({exc})") from None
            out[stem] = value
    return out


def _prediction(rec: dict) -> tuple[str, RowLine | None]:
    stem = Path(rec["image"]).stem
    if rec.get("lx1") is None or rec.get("lx2") is None or "width" not in rec:
        return stem, None
    return stem, RowLine(rec["lx1"], rec["lx2"], rec["width"], rec["height"], rec.get("confidence", 1.0),
                         bool(rec.get("anchor_fallback")))


def _load_predictions(path: Path) -> dict[str, RowLine | None]:
    preds = _records(path, "croprow detect record", _prediction)
    if not preds:  # every image would count as missed: a wrong file, not a result
        raise DataError(f"{path}: no croprow detect records")
    return preds


def _image_error(rec: dict) -> tuple[str, tuple[float, float] | None]:
    th, lx = rec["dtheta_deg"], rec["dlx2_px"]
    return Path(rec["image"]).stem, None if th is None else (float(th), float(lx))


def load_baseline(path: Path) -> dict[str, tuple[float, float] | None]:
    """(|Δθ|, |ΔLx2|) per image stem (None: not detected) from another run's ``per_image.jsonl`` (or the
    ``croprow eval`` folder holding it), for ``--baseline``."""
    path = Path(path)
    if path.is_dir():
        path = path / "per_image.jsonl"
    if not path.is_file():
        raise DataError(f"baseline not found: {path} (give a croprow eval folder or its per_image.jsonl)")
    return _records(path, "croprow eval per-image record", _image_error)


def _baseline_line(diff: dict, name: str) -> str:
    """One sentence of eval.md for a paired comparison (``metrics.paired_difference``)."""
    if not diff["images"]:
        return f"\nAgainst {name}: no image detected by both.\n"
    (a, b), (c, d) = diff["dtheta_diff_interval_deg"], diff["dlx2_diff_interval_px"]
    return (f"\nAgainst {name} on the {diff['images']} images both detected (this run minus the baseline; "
            f"paired bootstrap, {100 * diff['level']:.0f} %): Δθ {diff['dtheta_diff_deg']:+.3f}° "
            f"({a:+.3f} … {b:+.3f}), ΔLx2 {diff['dlx2_diff_px']:+.2f} px ({c:+.2f} … {d:+.2f}); "
            f"Δθ smaller on {diff['dtheta_better']}, larger on {diff['dtheta_worse']}.\n")


def _normaliser_line(overall: dict) -> str:
    """The sentence of eval.md under the table: ΔLx2's unit and ε's normalisers (none: nothing detected)."""
    if overall["theta_max_deg"] is None:
        return f"\nNo row detected in any of the {overall['images']} images: no errors to average.\n"
    return (f"\nΔLx2 in pixels of a {REFERENCE_WIDTH} px wide image; ε normalised by the set's maxima "
            f"(Δθmax {overall['theta_max_deg']:.2f}°, ΔLx2max {overall['lx2_max_px']:.1f} px).\n")


def _bootstrap(errors: list[LineError], block: int | None) -> dict:
    """How the report's intervals resample: the block length (given, or chosen from the errors'
    autocorrelation) and the lag-1 autocorrelation of |Δθ| in the set's order that argues for it."""
    th = [e.dtheta_deg for e in errors if e.detected]
    return {"block": report_block(errors) if block is None else int(block),
            "block_chosen": block is None, "draws": BOOTSTRAP_DRAWS,
            "lag1_autocorrelation_dtheta": float(autocorrelation(th, 1)[0]) if len(th) > 1 else None}


def _bootstrap_line(boot: dict) -> str:
    """The sentence of eval.md that says what the intervals assume."""
    how = ("images taken as independent" if boot["block"] == 1 else
           f"circular block bootstrap, runs of {boot['block']} consecutive images")
    why = " (from the errors' autocorrelation, Politis & White 2004)" if boot["block_chosen"] else " (--block)"
    lag1 = boot["lag1_autocorrelation_dtheta"]
    return (f"Intervals: 95 %, {boot['draws']} resamples, {how}{why}; lag-1 autocorrelation of |Δθ| in the "
            f"set's order {'–' if lag1 is None else f'{lag1:+.2f}'}.\n")


def _plot(path: Path, errors: list[LineError], cats: dict[str, dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    found = [e for e in errors if e.detected]
    rated = [e for e in found if e.confidence is not None]
    fig, axes = plt.subplots(1, 4 if rated else 3, figsize=(20 if rated else 15, 4.2))
    axes[0].hist([e.dtheta_deg for e in found], bins=40, color="tab:green")
    axes[0].set(xlabel="|Δθ| (deg)", ylabel="images", title="angle error")
    axes[1].hist([e.dlx2_px for e in found], bins=40, color="tab:blue")
    axes[1].set(xlabel=f"|ΔLx2| (px at {REFERENCE_WIDTH} width)", title="bottom-point error")
    names = list(cats)
    y = np.arange(len(names))
    axes[2].barh(y - 0.2, [cats[n]["dtheta_mean_deg"] or 0 for n in names], 0.4, label="Δθ mean (deg)")
    axes[2].barh(y + 0.2, [(cats[n]["dlx2_mean_px"] or 0) / 5 for n in names], 0.4, label="ΔLx2 mean / 5 (px)")
    axes[2].set_yticks(y, names, fontsize=8)
    axes[2].legend(fontsize=8)
    axes[2].set_title("per category")
    if rated:  # what a min_confidence would stop on: the frames left of it
        axes[3].scatter([e.confidence for e in rated], [e.dtheta_deg for e in rated], s=8, alpha=0.6)
        axes[3].set(xlabel="confidence", ylabel="|Δθ| (deg)", title="does the confidence predict the error?",
                    xlim=(0, 1.02))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def labelled_frames(data: Path, progress: bool = True, desc: str = "eval", keep: set[str] | None = None,
                    upright_only: bool = False):
    """(image path, RGB, the label's central row at the image's size) for each pair of ``data`` in its
    order (``keep``: of these stems; ``upright_only``: views whose central row is within UPRIGHT_DEG of the
    vertical); a label without a row is skipped with a warning."""
    from tqdm import tqdm

    for img_p, lab_p in tqdm(list_pairs(data, keep), desc=desc, unit="img", disable=not progress, file=sys.stderr):
        truth = central_row_from_label(read_label(lab_p))
        if truth is None:
            print(f"warning: {lab_p.name}: label has no row, image skipped", file=sys.stderr)
            continue
        if upright_only and abs(truth.theta_deg) >= UPRIGHT_DEG:
            continue
        rgb = read_rgb(img_p)
        yield img_p, rgb, truth.scaled(rgb.shape[1], rgb.shape[0])


def detector_line(about: dict) -> str:
    """``CropRowDetector.describe`` as one line of a report."""
    return (f"Detector: {about['model']} ({about['input_size']} input), network.flip_average "
            f"{'on' if about['flip_average'] else 'off'}, network.flip_below {about['flip_below']:g}, "
            f"colour.floor {about['colour_floor']:g}, colour.blue_floor {about['blue_floor']:g}.\n")


def evaluate_folder(data: Path, out: Path, detector=None, pred_path: Path | None = None,
                    categories_csv: Path | None = None, overlays: bool = False, progress: bool = True,
                    baseline: dict | None = None, baseline_name: str = "the baseline",
                    block: int | None = None, keep: set[str] | None = None, upright_only: bool = False) -> dict:
    """Detect (or read predictions), compare with the label-derived central row, write reports; with
    ``baseline`` (another run's errors, ``load_baseline``) also the paired difference to it. The
    intervals resample blocks of ``block`` consecutive images (None: the length the errors'
    autocorrelation calls for, ``metrics.report_block``; 1: images taken as independent)."""
    from ..rowline.overlay import draw_overlay

    # the given files first: a bad one fails before anything is written or detected
    preds = _load_predictions(pred_path) if pred_path else None
    cat_table = read_category_csv(categories_csv) if categories_csv else None
    out.mkdir(parents=True, exist_ok=True)
    if overlays:
        (out / "overlays").mkdir(exist_ok=True)
    errors, per_image, missing_pred, mirrored = [], [], 0, 0
    for img_p, rgb, truth in labelled_frames(data, progress, keep=keep, upright_only=upright_only):
        prob, twice = None, None
        if preds is not None:
            if img_p.stem not in preds:
                missing_pred += 1
            pred = preds.get(img_p.stem)
        else:
            det = detector.detect(rgb)
            pred, prob, twice = det.line, det.prob, det.mirrored
            mirrored += twice
        cats = ("all",) + (cat_table.get(img_p.stem, ("uncategorised",)) if cat_table is not None
                           else auto_categories(rgb, truth))
        pred = pred.scaled(rgb.shape[1], rgb.shape[0]) if pred is not None else None
        err = line_error(img_p.stem, pred, truth, cats)
        errors.append(err)
        per_image.append({"image": img_p.name, "dtheta_deg": err.dtheta_deg, "dlx2_px": err.dlx2_px,
                          "confidence": err.confidence, "mirrored": twice, "categories": list(cats),
                          "truth": [truth.lx1, truth.lx2],
                          "pred": None if pred is None else [pred.lx1, pred.lx2]})
        if overlays:
            img = draw_overlay(rgb, prob, pred, truth=truth,
                               **({"params": detector.tsm} if detector else {}))
            cv2.imwrite(str(out / "overlays" / f"{img_p.stem}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    if not errors:
        raise DataError(f"{data}: no labelled images to evaluate")
    if missing_pred:
        print(f"warning: {missing_pred} images had no prediction in {pred_path}; counted as not detected",
              file=sys.stderr)
    boot = _bootstrap(errors, block)
    overall = summarise(errors, block=boot["block"])
    cats = by_category(errors, boot["block"])
    conf = confidence_report(errors)
    about = detector.describe() | {"mirrored_frames": mirrored} if detector is not None else None
    # the data's last three folders, not its path on this machine (reports are shared and committed)
    shown = "/".join(Path(data).resolve().parts[-3:])
    md = (f"# croprow eval — {shown}\n\n" + markdown_table(cats)
          + _normaliser_line(overall) + (_bootstrap_line(boot) if overall["detected"] else ""))
    if about is not None:
        md += "\n" + detector_line(about) + (f"The mirror pass ran on {mirrored} of {len(errors)} images.\n"
                                             if mirrored else "")
    if conf:
        md += (f"\nConfidence vs error: Spearman ρ {conf['spearman_confidence_dtheta']:+.2f} with |Δθ|, "
               f"{conf['spearman_confidence_dlx2']:+.2f} with |ΔLx2|; the {conf['least_confident_images']} least "
               f"confident images {conf['least_confident_dtheta_mean_deg']:.2f}° / "
               f"{conf['least_confident_dlx2_mean_px']:.1f} px, the others {conf['others_dtheta_mean_deg']:.2f}° / "
               f"{conf['others_dlx2_mean_px']:.1f} px.\n")
    diff = None
    if baseline is not None:
        diff = paired_difference(errors, baseline, block=boot["block"])
        diff["baseline"] = baseline_name
        md += _baseline_line(diff, baseline_name)
    (out / "eval.md").write_text(md)
    (out / "eval.json").write_text(json.dumps({"data": shown, "detector": about, "overall": overall,
                                               "confidence": conf,
                                                   "categories": cats, "baseline": diff, "bootstrap": boot}, indent=1))
    with open(out / "per_image.jsonl", "w") as fh:
        for rec in per_image:
            fh.write(json.dumps(rec) + "\n")
    _plot(out / "eval.png", errors, cats)
    return {"overall": overall, "categories": cats, "confidence": conf, "baseline": diff, "markdown": md}
