"""``croprow adapt``: fine-tune the network on unlabelled frames of a user's field by self-training (no ROS).

The current model labels the frames itself: a frame becomes a training target only where its line is
confident and the frame's mirror image gives the same line (and, in a bag, the frame before it does too).
The target is the thresholded mean of the frame's and the mirror's probability maps, every row the two see
together, not a mask drawn from the one agreed line: the training labels draw every row of a frame (the
Triangle Scan picks the central one), so a target of the central row alone would teach the network to
erase the others. Pixels where the two maps disagree are left out of the loss.
"""
from __future__ import annotations

import json
import math
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import cv2
import numpy as np
import torch

from croprow_msgs_py.config import setting
from croprow_msgs_py.errors import ConfigError, DataError

from ..evaluation.metrics import REFERENCE_WIDTH
from ..rowline.tsm import RowLine
from .dataset import IMAGE_SUFFIXES, Augmenter, Sample, read_rgb
from .model_io import DEFAULT_MODEL, MODELS, load_checkpoint, save_checkpoint
from .splits import known_test_hashes, refuse_test_images
from .train import make_batch, optimiser_step, segmentation_loss
from .train_config import TrainConfig

IGNORE = 2  # a pseudo-label's value where the frame's and the mirror's maps disagree (left out of the loss)
_TRAIN_DEFAULTS = {f.name: f.default for f in fields(TrainConfig)}
_SQUARE = (REFERENCE_WIDTH, REFERENCE_WIDTH)  # lines compared as croprow eval scores them


@dataclass(frozen=True)
class AdaptParams:
    """How ``croprow adapt`` labels the frames and fine-tunes the network (the flags of the same names)."""

    epochs: int = setting(3, "epochs of fine-tuning in each round")
    rounds: int = setting(1, "self-training rounds: each labels the frames with the newest model and fine-tunes it")
    lr: float = setting(2e-4, "peak learning rate (one cycle a round); low: the model is nudged, not retrained")
    batch_size: int = setting(8, "frames a step")
    frames: int = setting(400, "most frames used, evenly spaced over the folder or bag (0: all)")
    min_confidence: float = setting(0.7, "a frame is a pseudo-label only where its line's confidence is at least "
                                         "this (the line's line_support, 0..1)")
    heading_tolerance_deg: float = setting(2.0, "the frame's and its mirror image's lines (in a bag also the frame "
                                                "before it) agree when their headings differ by at most this")
    bottom_tolerance_px: float = setting(10.0, "… and their bottom points by at most this (px of a 512 px wide frame)")
    min_frames: int = setting(8, "fewer confident or agreed frames than this: refused (no rows the model can find)")
    seed: int = setting(0, "augmentation and batch order")

    def __post_init__(self) -> None:
        bad = [k for k, ok in {
            "epochs": self.epochs >= 1, "rounds": self.rounds >= 1, "lr": 0 < self.lr < 1,
            "batch_size": self.batch_size >= 1, "frames": self.frames >= 0,
            "min_confidence": 0 <= self.min_confidence <= 1,
            "heading_tolerance_deg": self.heading_tolerance_deg > 0,
            "bottom_tolerance_px": self.bottom_tolerance_px > 0, "min_frames": self.min_frames >= 1}.items() if not ok]
        if bad:
            raise ValueError(f"invalid adapt setting(s): {', '.join(f'{k}={getattr(self, k)!r}' for k in bad)}")


class NoRowsError(DataError):
    """The frames show no crop rows the model can find: nothing to adapt to."""


@dataclass
class Frame:
    name: str
    image: np.ndarray  # HxWx3 uint8 RGB at the network's input size
    previous: np.ndarray | None = None  # in a bag: the image message before it, at the same size


# why a frame is not a pseudo-label, in the order they are checked
REASONS = ("no_line", "unsure", "mirror_disagrees", "previous_disagrees")


def check_out(out: Path, model: str | Path | None) -> None:
    """ConfigError for an --out-file that is a shipped model (or in their folder) or the model adapted from."""
    target = Path(out).resolve()
    if target.parent == MODELS.resolve() or target.is_dir():
        raise ConfigError(f"--out-file {out} is {'a folder' if target.is_dir() else 'in the shipped models folder'}: "
                          "give a new model file elsewhere, e.g. --out-file my_field.pt")
    source = Path(model) if model else DEFAULT_MODEL
    if not source.is_file() and source.parent == Path(".") and (MODELS / source).is_file():
        source = MODELS / source
    if source.exists() and source.resolve() == target:
        raise ConfigError(f"--out-file {out} is the model adapted from: give a new model file")


def is_bag(path: Path) -> bool:
    path = Path(path)
    return (path.is_dir() and (path / "metadata.yaml").is_file()) or path.suffix in (".mcap", ".db3")


def _spread(total: int, most: int) -> list[int]:
    """``most`` indices (all when 0 or more than ``total``) evenly spaced over ``total``."""
    if most <= 0 or most >= total:
        return list(range(total))
    return sorted(set(np.linspace(0, total - 1, most).round().astype(int).tolist()))


def _fit(rgb: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    return cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)


def read_frames(source: Path, size: tuple[int, int], most: int = 0, image_topic: str | None = None,
                progress: bool = True) -> tuple[list[Frame], dict]:
    """The frames of a folder of images (a CRDLD-style folder: its image/ only) or of a bag's image topic,
    at the network's input ``size`` (width, height), at most ``most`` of them evenly spaced (0: all); and
    what was read (``source``, ``kind``, ``frames_seen``, ``unreadable``, ``image_topic``)."""
    from tqdm import tqdm

    source = Path(source)
    frames: list[Frame] = []
    unreadable = 0
    if is_bag(source):
        from ..ros.bag_detect import bag_image_count, bag_images

        topic, total = bag_image_count(source, image_topic)
        wanted = _spread(total, most)
        for index, _, rgb, previous in tqdm(bag_images(source, topic, set(wanted)), total=len(wanted),
                                            desc="reading frames", unit="frame", disable=not progress,
                                            file=sys.stderr):
            if isinstance(rgb, DataError) or min(rgb.shape[:2]) < 16:
                unreadable += 1
                continue
            frames.append(Frame(f"{topic}#{index}", _fit(rgb, size),
                                None if previous is None or min(previous.shape[:2]) < 16 else _fit(previous, size)))
        return frames, {"source": str(source), "kind": "bag", "image_topic": topic, "frames_seen": total,
                        "unreadable": unreadable}
    if image_topic:
        raise ConfigError(f"--image-topic is for a bag; {source} is not one")
    if not source.is_dir():
        raise DataError(f"{source} is neither a folder of images nor a rosbag2 bag")
    folder = source / "image" if (source / "image").is_dir() else source
    paths = sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
    if not paths:
        raise DataError(f"{folder} holds no image files ({', '.join(IMAGE_SUFFIXES)})")
    chosen = _spread(len(paths), most)
    # fine-tuning is training: a test image among the frames would make the model's test score no result
    refuse_test_images([paths[i] for i in chosen], known_test_hashes(folder.parent, folder.parent.parent),
                       "croprow adapt")
    for i in tqdm(chosen, desc="reading frames", unit="frame", disable=not progress, file=sys.stderr):
        try:
            rgb = read_rgb(paths[i])
        except DataError:
            unreadable += 1
            continue
        if min(rgb.shape[:2]) < 16:
            unreadable += 1
            continue
        frames.append(Frame(str(paths[i].relative_to(folder)), _fit(rgb, size)))
    return frames, {"source": str(source), "kind": "folder", "frames_seen": len(paths), "unreadable": unreadable}


def _square(line: RowLine) -> RowLine:
    return line.scaled(*_SQUARE)


def _agree(a: RowLine, b: RowLine, p: AdaptParams) -> tuple[bool, float, float]:
    """Whether two lines of one frame size agree, with their heading (°) and bottom (px at 512) differences."""
    sa, sb = _square(a), _square(b)
    dtheta, dlx2 = abs(sa.theta_deg - sb.theta_deg), abs(sa.lx2 - sb.lx2)
    return dtheta <= p.heading_tolerance_deg and dlx2 <= p.bottom_tolerance_px, dtheta, dlx2


def pseudo_labels(detector, frames: list[Frame], p: AdaptParams, progress: bool = True,
                  desc: str = "pseudo-labels") -> tuple[list[Sample], list[dict]]:
    """The detector's pseudo-labels of ``frames`` and one record a frame (its line's confidence, the mirror's
    differences to it, ``reason`` when it is not used). A label is 1 where the mean of the frame's and the
    mirror's maps is a row, 0 where it is not and ``IGNORE`` where the two maps disagree."""
    from tqdm import tqdm

    threshold = detector.tsm.mask_threshold
    samples, records = [], []
    for f in tqdm(frames, desc=desc, unit="frame", disable=not progress, file=sys.stderr):
        x = detector.prepare(f.image)
        own, mirror = detector.infer(x), detector.infer(x, mirrored=True)
        line = detector.locate(own, detector.size).line
        mline = detector.locate(mirror, detector.size).line
        rec: dict = {"frame": f.name, "confidence": None if line is None else round(float(line.confidence), 4)}
        if line is not None and mline is not None:
            ok, dtheta, dlx2 = _agree(line, mline, p)
            rec.update(mirror_agrees=ok, mirror_dtheta_deg=round(dtheta, 3), mirror_dlx2_px=round(dlx2, 2))
        if line is None:
            rec["reason"] = "no_line"
        elif line.confidence < p.min_confidence:
            rec["reason"] = "unsure"
        elif not rec.get("mirror_agrees"):
            rec["reason"] = "mirror_disagrees"
        elif f.previous is not None:
            before = detector.locate(detector.infer(detector.prepare(f.previous)), detector.size).line
            if before is None or not _agree(line, before, p)[0]:
                rec["reason"] = "previous_disagrees"
        records.append(rec)
        if "reason" in rec:
            continue
        a, b = own > threshold, mirror > threshold
        label = ((own + mirror) * 0.5 > threshold).astype(np.uint8)
        label[a != b] = IGNORE
        samples.append(Sample(f.name, f.image, label))
    return samples, records


def _mean(values: list) -> float | None:
    return round(float(np.mean(values)), 4) if values else None


def _fmt(value: float | None, digits: int = 3) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def summary(records: list[dict]) -> dict:
    """What a labelling pass found: lines, their mean confidence (over the frames with one, and over every
    frame with 0 for none), agreement with the mirror image, pseudo-labels and why the others were refused."""
    n = len(records)
    conf = [r["confidence"] for r in records if r["confidence"] is not None]
    both = [r for r in records if "mirror_agrees" in r]
    reasons = {k: sum(r.get("reason") == k for r in records) for k in REASONS}
    return {"frames": n, "lines": len(conf), "mean_confidence": _mean(conf),
            "mean_confidence_all": round(float(sum(conf)) / n, 4) if n else None,
            "mirror_agreement": round(sum(r["mirror_agrees"] for r in both) / n, 4) if n else None,
            "mirror_dtheta_mean_deg": _mean([r["mirror_dtheta_deg"] for r in both]),
            "mirror_dlx2_mean_px": _mean([r["mirror_dlx2_px"] for r in both]),
            "pseudo_labels": n - sum(reasons.values()), "refused": reasons}


def fine_tune(model, samples: list[Sample], p: AdaptParams, device: torch.device, rng: np.random.Generator,
              progress: bool = True, desc: str = "fine-tune") -> list[float]:
    """``p.epochs`` epochs over the pseudo-labels with croprow train's augmentation and loss (``IGNORE``
    pixels weighted 0), one learning-rate cycle; returns each epoch's mean loss."""
    from tqdm import tqdm

    model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=p.lr, weight_decay=_TRAIN_DEFAULTS["weight_decay"])
    steps = math.ceil(len(samples) / p.batch_size)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, p.lr, total_steps=p.epochs * steps, pct_start=0.1)
    aug = Augmenter(rng)
    losses = []
    for epoch in range(p.epochs):
        order = rng.permutation(len(samples))
        total = 0.0
        bar = tqdm(range(steps), desc=f"{desc} epoch {epoch + 1}/{p.epochs}", disable=not progress, file=sys.stderr)
        for step in bar:
            x, y, _ = make_batch(samples, order[step * p.batch_size:(step + 1) * p.batch_size], aug)
            x, y = x.to(device), y.to(device)
            weight = (y != IGNORE).float()
            loss = segmentation_loss(model(x), (y == 1).float(), _TRAIN_DEFAULTS["pos_weight"],
                                     _TRAIN_DEFAULTS["dice_weight"], weight)
            total += optimiser_step(loss, opt, sched)
            bar.set_postfix(loss=f"{total / (step + 1):.4f}")
        losses.append(round(total / steps, 5))
    return losses


def _refuse(records: list[dict], p: AdaptParams) -> None:
    """NoRowsError unless at least ``p.min_frames`` frames have a confident line and as many are agreed."""
    n = len(records)
    confident = sum(r["confidence"] is not None and r["confidence"] >= p.min_confidence for r in records)
    used = sum("reason" not in r for r in records)
    beside = " and the frame before" if any(r.get("reason") == "previous_disagrees" for r in records) else ""
    if confident < p.min_frames:
        raise NoRowsError(f"the frames show no crop rows the model can find: {confident} of {n} frames gave a line "
                          f"with confidence >= {p.min_confidence} ({p.min_frames} needed); nothing written")
    if used < p.min_frames:
        raise NoRowsError(f"the frames show no crop rows the model can find reliably: {confident} of {n} frames gave "
                          f"a confident line, but only {used} of them the same line as their mirror image"
                          f"{beside} ({p.min_frames} needed); nothing written")


def adapt(source: Path, out: Path, model_path: str | Path | None = None, p: AdaptParams = AdaptParams(),
          image_topic: str | None = None, device: str = "cpu", threads: int | None = None,
          progress: bool = True, log=sys.stderr) -> dict:
    """Self-train the model at ``model_path`` (default: the shipped default) on the frames of ``source`` and
    write it to ``out``, with its report beside it (``report_paths``); returns the report. Nothing is
    written when the frames are refused (NoRowsError)."""
    from ..detector import CropRowDetector, DetectorConfig

    check_out(out, model_path)
    if threads:
        torch.set_num_threads(threads)
    dev = torch.device(device)
    t0 = time.time()
    model, source_extra = load_checkpoint(model_path, str(dev))  # a bad model fails before the frames are read
    name = Path(model_path).name if model_path else DEFAULT_MODEL.name
    size = model.config.input_shape[::-1]
    frames, read = read_frames(source, size, p.frames, image_topic, progress)
    if not frames:
        raise NoRowsError(f"no readable frames in {source} ({read['unreadable']} unreadable); nothing written")
    detector = CropRowDetector(DetectorConfig(model_path=model_path, device=device, threads=threads))
    samples, records = pseudo_labels(detector, frames, p, progress, "pseudo-labels (round 1)")
    _refuse(records, p)
    before = summary(records)
    rng = np.random.default_rng(p.seed)
    torch.manual_seed(p.seed)
    rounds = []
    with tempfile.TemporaryDirectory(prefix="croprow_adapt_") as tmp:
        for r in range(p.rounds):
            if r:
                samples, records = pseudo_labels(detector, frames, p, progress, f"pseudo-labels (round {r + 1})")
                if len(samples) < p.min_frames:
                    print(f"round {r + 1}: only {len(samples)} pseudo-labels; the rounds stop here", file=log)
                    break
            losses = fine_tune(model, samples, p, dev, rng, progress, f"round {r + 1}/{p.rounds}")
            rounds.append({"round": r + 1, "labelled_by": name if r == 0 else f"round {r}",
                           "pseudo_labels": len(samples), "refused": summary(records)["refused"], "loss": losses})
            model.eval()
            save_checkpoint(Path(tmp) / "adapted.pt", model)
            detector = CropRowDetector(DetectorConfig(model_path=Path(tmp) / "adapted.pt", device=device,
                                                      threads=threads))
        _, records = pseudo_labels(detector, frames, p, progress, "the adapted model on the frames")
    after = summary(records)
    report = {"model": name, "out": str(out), **read, "frames_read": len(frames), "input_size": "{}x{}".format(*size),
              "settings": asdict(p), "before": before, "after": after, "rounds": rounds,
              "seconds": round(time.time() - t0, 1)}
    extra = {"adapted_from": name, "adapt": {k: report[k] for k in ("source", "kind", "frames_read", "settings")},
             "pseudo_labels": [r["pseudo_labels"] for r in rounds]}
    if "train_config" in source_extra:  # the labelled recipe of the network adapted stays with it
        extra["train_config"] = source_extra["train_config"]
    save_checkpoint(out, model, extra)
    js, md = report_paths(out)
    js.write_text(json.dumps(report, indent=1) + "\n")
    md.write_text(markdown(report))
    return report


def report_paths(out: Path) -> tuple[Path, Path]:
    """The JSON and Markdown reports beside an adapted model: OUT.adapt.json and OUT.adapt.md."""
    base = Path(out).with_suffix("")
    return Path(f"{base}.adapt.json"), Path(f"{base}.adapt.md")


def markdown(rep: dict) -> str:
    b, a = rep["before"], rep["after"]
    topic = f", topic {rep['image_topic']}" if rep.get("image_topic") else ""
    lines = [f"# croprow adapt: {rep['model']} → {Path(rep['out']).name}", "",
             f"{rep['frames_seen']} frames in {rep['source']} ({rep['kind']}{topic}), {rep['frames_read']} read "
             f"({rep['unreadable']} unreadable), input {rep['input_size']}, {rep['seconds']:.0f} s.", "",
             "| on the frames | before | after |", "|---|---|---|",
             f"| lines found | {b['lines']} | {a['lines']} |",
             f"| mean line confidence (frames with a line) | {_fmt(b['mean_confidence'])} | "
             f"{_fmt(a['mean_confidence'])} |",
             f"| mean line confidence (every frame, none = 0) | {_fmt(b['mean_confidence_all'])} | "
             f"{_fmt(a['mean_confidence_all'])} |",
             f"| share of frames whose line agrees with the mirror image's | {_fmt(b['mirror_agreement'])} | "
             f"{_fmt(a['mirror_agreement'])} |",
             f"| mean heading difference to the mirror's line (°) | {_fmt(b['mirror_dtheta_mean_deg'], 2)} | "
             f"{_fmt(a['mirror_dtheta_mean_deg'], 2)} |",
             f"| mean bottom-point difference to the mirror's line (px at 512) | {_fmt(b['mirror_dlx2_mean_px'], 2)} | "
             f"{_fmt(a['mirror_dlx2_mean_px'], 2)} |",
             f"| frames that would be pseudo-labels | {b['pseudo_labels']} | {a['pseudo_labels']} |", "",
             "| round | labelled by | pseudo-labels | loss by epoch |", "|---|---|---|---|"]
    for r in rep["rounds"]:
        lines.append(f"| {r['round']} | {r['labelled_by']} | {r['pseudo_labels']} | "
                     f"{', '.join(f'{x:.4f}' for x in r['loss'])} |")
    refused = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in b["refused"].items())
    lines += ["", f"Frames refused as pseudo-labels in round 1: {refused}.", "",
              "These are the model's own measures on the frames it was adapted on, not errors against labels: "
              "score it on labelled frames of the field with `croprow eval`.", ""]
    return "\n".join(lines)
