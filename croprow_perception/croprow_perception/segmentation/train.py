"""Training loop for the crop-row U-Net (CPU by default, CUDA when available)."""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from croprow_msgs_py.errors import ConfigError

from ..evaluation.groundtruth import central_row_from_label
from ..evaluation.metrics import REFERENCE_WIDTH, line_error, summarise
from ..rowline.tsm import TSMParams, triangle_scan
from .dataset import Augmenter, Sample, list_pairs, load_folder, thin_label
from .model_io import load_checkpoint, save_checkpoint, to_input
from .splits import UPRIGHT_DEG, known_test_hashes, refuse_test_images, split_stems
from .train_config import COLOUR_AUGMENTATIONS, GEOMETRIES, TrainConfig
from .unet import UNet, UNetConfig, fuse_batchnorm, strided_from_full


def segmentation_loss(logits: torch.Tensor, target: torch.Tensor, pos_weight: float, dice_weight: float,
                      weight: torch.Tensor | None = None) -> torch.Tensor:
    """Weighted BCE + Dice; ``weight`` (0/1, the targets' shape): only its pixels count (``croprow adapt``
    leaves out those its pseudo-labels are unsure of)."""
    pw = torch.tensor(pos_weight, device=logits.device)
    p = torch.sigmoid(logits)
    if weight is None:
        bce = F.binary_cross_entropy_with_logits(logits, target, pos_weight=pw)
    else:
        bce = (F.binary_cross_entropy_with_logits(logits, target, weight=weight, pos_weight=pw, reduction="sum")
               / weight.sum().clamp(min=1.0))
        p, target = p * weight, target * weight
    inter = (p * target).sum(dim=(1, 2, 3))
    dice = 1 - (2 * inter + 1) / (p.sum(dim=(1, 2, 3)) + target.sum(dim=(1, 2, 3)) + 1)
    return bce + dice_weight * dice.mean()


def optimiser_step(loss: torch.Tensor, opt, sched) -> float:
    """One step of the optimiser and its schedule down ``loss``'s gradient; the loss's value."""
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    sched.step()
    return loss.item()


def make_batch(samples: list[Sample], idx: np.ndarray, aug: Augmenter | None):
    """(input, labels, the teachers' input): the teachers see each augmented image before its rows are
    painted over (``Augmenter.row_erase``) or it is recoloured (``--colour wide``), so their probabilities
    keep the row the student must find."""
    imgs, labs, seen = [], [], []
    for i in idx:
        s = samples[i]
        img, lab = aug(s.image, s.label) if aug else (s.image, s.label)
        student = aug.student(img, lab) if aug else img
        imgs.append(student)
        labs.append(lab)
        seen.append(img)
    x = to_input(np.stack(imgs))
    y = torch.from_numpy(np.stack(labs).astype(np.float32))[:, None]
    same = all(a is b for a, b in zip(imgs, seen))
    return x, y, (x if same else to_input(np.stack(seen)))


_SQUARE = (REFERENCE_WIDTH, REFERENCE_WIDTH)


@torch.inference_mode()
def validate(model: UNet, samples: list[Sample], device: torch.device, tsm: TSMParams) -> dict:
    """Pixel IoU and the paper's line metrics on a validation set."""
    model.eval()
    inter = union = 0.0
    errors = []
    for start in range(0, len(samples), 16):
        chunk = samples[start : start + 16]
        x, y, _ = make_batch(chunk, np.arange(len(chunk)), None)
        prob = torch.sigmoid(model(x.to(device))).cpu().numpy()[:, 0]
        pred = prob > 0.5
        lab = y.numpy()[:, 0] > 0.5
        inter += float((pred & lab).sum())
        union += float((pred | lab).sum())
        for s, pm in zip(chunk, prob):
            truth = central_row_from_label(s.label)
            if truth is not None:  # in a square frame's pixels (a non-square input too), as croprow eval's
                errors.append(line_error(s.name, triangle_scan(pm, tsm), truth.scaled(*_SQUARE)))
    stats = summarise(errors)
    stats["iou"] = inter / max(union, 1.0)
    return stats


def _score(stats: dict) -> float:
    """Model selection: paper metrics, each relative to our targets (1.5°, 10 px); misses count heavily."""
    if not stats.get("detected"):
        return math.inf
    return stats["dtheta_mean_deg"] / 1.5 + stats["dlx2_mean_px"] / 10 + 10 * (1 - stats["detection_rate"])


def soup(models: list[UNet]) -> UNet:
    """The uniform mean of the weights (and BatchNorm statistics) of networks fine-tuned from one
    checkpoint (a model soup, Wortsman et al. 2022): one network, no cost a frame. Why: what several seeds
    learned in one network (the shipped default is such a soup: models/README.md). ConfigError unless all
    share one architecture."""
    if not models:
        raise ConfigError("a soup needs at least one model")
    first = models[0]
    for m in models[1:]:
        if m.config != first.config:
            raise ConfigError(f"cannot average models of different architectures: {first.config} and {m.config}")
    states = [m.state_dict() for m in models]
    mean = {k: (torch.stack([st[k].float() for st in states]).mean(dim=0).to(v.dtype) if v.is_floating_point()
                else v.clone()) for k, v in states[0].items()}
    out = UNet(first.config).to(next(first.parameters()).device)
    out.load_state_dict(mean)
    return out.eval()


def _init_weights(model: UNet, path: str) -> None:
    """Start from a checkpoint's weights: the same architecture at any input size (the weights do not
    depend on it), or a full-resolution model for a strided-stem one (its lower levels carried over)."""
    init_model, _ = load_checkpoint(path)
    same = replace(init_model.config, input_size=model.config.input_size, input_height=model.config.input_height)
    if same == model.config:
        model.load_state_dict(init_model.state_dict())
    elif replace(same, stem_stride=model.config.stem_stride) == model.config and model.config.stem_stride == 2:
        fresh = strided_from_full(init_model, model)
        print(f"--init {path}: full-resolution weights carried over; new: {', '.join(fresh)}", flush=True)
    else:
        raise ConfigError(f"--init {path} has architecture {init_model.config}, not {model.config}")


def _teachers(cfg: TrainConfig, device: torch.device) -> list:
    """The distillation teachers (folded, frozen); none without ``cfg.teachers``."""
    if not cfg.teachers:
        return []
    return [fuse_batchnorm(load_checkpoint(path, str(device))[0]).eval() for path in cfg.teachers]


def distilled_targets(teachers: list, x: torch.Tensor, y: torch.Tensor, distill: float,
                      flip: bool = False) -> torch.Tensor:
    """The labels, blended with the teachers' mean probability on the same augmented images: a student
    learns where its teachers are unsure too, not only the labels' hard 0/1. A teacher of another input
    size sees the batch resized to its size (bilinear), and its probabilities are resized back. Why
    several: networks of other sizes err on other frames, and their mean is surer than each alone.
    ``flip``: each teacher also sees the batch mirrored left-right, its map mirrored back into the mean — a
    flip-averaged teacher. Why: the default network is not symmetric and the mean of its map and its mirror
    image's scores better than either (docs/results/perception_v2/blue_lift_mission_fix/flip_probe.txt), but a
    second pass at run time costs the network's time again (flip_average/bench_perception.md)."""
    if not teachers:
        return y
    size = x.shape[-2:]
    with torch.no_grad():
        probs = []
        for t in teachers:
            n = t.config.input_shape
            xt = x if n == tuple(size) else F.interpolate(x, size=n, mode="bilinear", align_corners=False)
            for mirrored in ((False, True) if flip else (False,)):
                p = torch.sigmoid(t(xt.flip(-1) if mirrored else xt))
                p = p.flip(-1) if mirrored else p
                probs.append(p if p.shape[-2:] == size else F.interpolate(p, size=size, mode="bilinear",
                                                                          align_corners=False))
        soft = torch.stack(probs).mean(dim=0)
    return (1.0 - distill) * y + distill * soft


def upright(samples: list[Sample]) -> list[Sample]:
    """The samples a forward camera could have taken: a central row within UPRIGHT_DEG of the vertical."""
    out = []
    for s in samples:
        truth = central_row_from_label(s.label)
        if truth is not None and abs(truth.theta_deg) < UPRIGHT_DEG:
            out.append(s)
    return out


def _refuse_test(cfg: TrainConfig, dirs: list[str], keeps: list, val_keep) -> None:
    """TestSplitError when a training or validation image is one of a known test split (by content): a
    checkpoint chosen on test frames fits them, and its test score stops being a result."""
    roots = {Path(d).parent for d in dirs} | ({Path(cfg.val_dir).parent} if cfg.val_dir else set())
    hashes = known_test_hashes(*roots)
    for d, keep in zip(dirs, keeps):
        refuse_test_images([p for p, _ in list_pairs(Path(d), keep)], hashes, "croprow train")
    if cfg.val_dir:
        refuse_test_images([p for p, _ in list_pairs(Path(cfg.val_dir), val_keep)], hashes,
                           "croprow train (validation)")


def train(cfg: TrainConfig, resume: bool = False, progress: bool = True) -> dict:
    """Train, validate each epoch, keep last.pt (resumable), best.pt and final.pt (the newest epoch);
    returns the best stats."""
    from tqdm import tqdm

    if cfg.label_thin < 0 or cfg.epochs < 1:
        raise ConfigError(f"--epochs must be >= 1 and --label-thin >= 0, got {cfg.epochs} and {cfg.label_thin}")
    if cfg.input_height < 0:
        raise ConfigError(f"--input-height must be >= 0 (0: a square input), got {cfg.input_height}")
    if cfg.stem_stride not in (1, 2):
        raise ConfigError(f"--stem-stride must be 1 or 2, got {cfg.stem_stride}")
    if not 0.0 <= cfg.row_erase <= 1.0:
        raise ConfigError(f"--row-erase must be in [0, 1], got {cfg.row_erase}")
    if cfg.colour not in COLOUR_AUGMENTATIONS:
        raise ConfigError(f"--colour must be one of {', '.join(COLOUR_AUGMENTATIONS)}, got {cfg.colour!r}")
    if cfg.geometry not in GEOMETRIES:
        raise ConfigError(f"--geometry must be one of {', '.join(GEOMETRIES)}, got {cfg.geometry!r}")
    if cfg.teachers and not 0.0 < cfg.distill <= 1.0:
        raise ConfigError(f"--distill must be in (0, 1], got {cfg.distill}")
    if cfg.teacher_flip and not cfg.teachers:
        raise ConfigError("--teacher-flip needs a --teacher")
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    device = torch.device("cuda" if cfg.device == "auto" and torch.cuda.is_available() else
                          ("cpu" if cfg.device == "auto" else cfg.device))
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(cfg.seed)
    torch.manual_seed(cfg.seed)
    # the model, its --init and the teachers before the data: a bad file or architecture fails at once
    model = UNet(UNetConfig(3, cfg.base_channels, cfg.depth, cfg.input_size, cfg.stem_stride,
                            cfg.input_height)).to(device)
    if cfg.init:
        _init_weights(model, cfg.init)
    teachers = _teachers(cfg, device)
    dirs = [cfg.train_dir] if isinstance(cfg.train_dir, str) else list(cfg.train_dir)
    size = model.config.input_shape[::-1]  # (width, height)
    keeps = [split_stems(Path(d), cfg.train_split) if cfg.train_split else None for d in dirs]
    # validation scores the whole frames, as the camera sends them and croprow eval --split val scores them
    val_keep = split_stems(Path(cfg.val_dir), cfg.val_split, ("whole",)) if cfg.val_dir and cfg.val_split else None
    _refuse_test(cfg, dirs, keeps, val_keep)
    train_set = [s for d, keep in zip(dirs, keeps) for s in load_folder(Path(d), size, progress, keep)]
    if cfg.label_thin:  # thinner targets for training only: validation scores lines, not masks
        train_set = [replace(s, label=thin_label(s.label, cfg.label_thin)) for s in train_set]
    val_set = upright(load_folder(Path(cfg.val_dir), size, progress, val_keep)) if cfg.val_dir else []
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    steps_per_epoch = math.ceil(len(train_set) / cfg.batch_size)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, cfg.lr, total_steps=cfg.epochs * steps_per_epoch, pct_start=0.1)
    start_epoch, best, history = 0, math.inf, []
    last = out / "last.pt"
    if resume and last.is_file():
        state = torch.load(last, map_location="cpu", weights_only=False)
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["opt"])
        sched.load_state_dict(state["sched"])
        start_epoch, best, history = state["epoch"] + 1, state["best"], state["history"]
        rng = np.random.default_rng(cfg.seed + start_epoch)
    aug = Augmenter(rng, cfg.row_erase, cfg.colour, cfg.geometry)
    tsm = TSMParams()
    best_stats: dict = {}
    for epoch in range(start_epoch, cfg.epochs):
        model.train()
        order = rng.permutation(len(train_set))
        t0, total = time.time(), 0.0
        bar = tqdm(range(steps_per_epoch), desc=f"epoch {epoch + 1}/{cfg.epochs}", disable=not progress)
        for step in bar:
            x, y, xt = make_batch(train_set, order[step * cfg.batch_size : (step + 1) * cfg.batch_size], aug)
            x, y, xt = x.to(device), y.to(device), xt.to(device)
            target = distilled_targets(teachers, xt, y, cfg.distill, cfg.teacher_flip)
            total += optimiser_step(segmentation_loss(model(x), target, cfg.pos_weight, cfg.dice_weight), opt, sched)
            bar.set_postfix(loss=f"{total / (step + 1):.4f}")
        record = {"epoch": epoch + 1, "loss": total / steps_per_epoch, "seconds": time.time() - t0}
        if val_set:
            stats = validate(model, val_set, device, tsm)
            record.update({k: stats[k] for k in ("iou", "dtheta_mean_deg", "dlx2_mean_px", "detection_rate")})
            score = _score(stats)
        else:
            stats, score = {}, -epoch  # without validation the newest model is the best
        history.append(record)
        print(json.dumps(record), flush=True)
        extra = {"train_config": asdict(cfg), "epoch": epoch + 1, "val": stats}
        if score < best or best == math.inf:  # until an epoch finds rows, the newest model is the best
            best, best_stats = score, stats
            save_checkpoint(out / "best.pt", model, extra)
        save_checkpoint(out / "final.pt", model, extra)  # the newest epoch, for `--keep final`
        torch.save({"model": model.state_dict(), "opt": opt.state_dict(), "sched": sched.state_dict(),
                    "epoch": epoch, "best": best, "history": history}, last)
        (out / "history.json").write_text(json.dumps(history, indent=1))
    if not best_stats and (out / "best.pt").is_file():
        best_stats = load_checkpoint(out / "best.pt")[1].get("val", {})
    return best_stats
