"""User-facing verbs of the perception core: train, detect, eval, bench perception."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .params_cli import add_tsm_args, tsm_from_args

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")


def _model_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", default=None, help="checkpoint (default: the shipped croprow_unet.pt)")
    p.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's)")
    add_tsm_args(p)


def register(sub: argparse._SubParsersAction, bench: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train the crop-row U-Net on a CRDLD-style folder")
    p.add_argument("--data", type=Path, action="append", default=None,
                   help="folder with image/ and label/ (or with train/ and test/); repeat to mix data sets "
                        "(e.g. real + sim); default ../shared/data/crdld_v1")
    p.add_argument("--val", type=Path, default=None, help="validation folder (default: DATA/../test or DATA/test)")
    p.add_argument("--out", type=Path, default=Path("runs/train"), help="run folder (checkpoints, history)")
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--batch-size", type=int, default=12)
    p.add_argument("--lr", type=float, default=3e-3)
    p.add_argument("--base-channels", type=int, default=8)
    p.add_argument("--depth", type=int, default=4)
    p.add_argument("--input-size", type=int, default=256)
    p.add_argument("--rgbd", action="store_true", help="train on RGB + depth/")
    p.add_argument("--device", default="auto", help="auto (CUDA when present), cpu, cuda")
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    p.add_argument("--export", type=Path, default=None, help="copy the best checkpoint here when done")
    p.add_argument("--init", type=Path, default=None, help="start from this checkpoint (fine-tuning)")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("detect", help="detect the central crop row in images")
    p.add_argument("paths", nargs="+", type=Path, help="image files or folders")
    p.add_argument("--out", default="-", help="JSON-lines output file (default: stdout)")
    p.add_argument("--overlays", type=Path, default=None, help="write overlay PNGs to this folder")
    _model_args(p)
    p.set_defaults(func=cmd_detect)

    p = sub.add_parser("eval", help="score detections against CRDLD label masks (paper metrics)")
    p.add_argument("--data", type=Path, default=None, help="folder with image/ and label/ (default: crdld_v1/test)")
    p.add_argument("--pred", type=Path, default=None, help="results.jsonl from 'croprow detect' (default: run it)")
    p.add_argument("--out", type=Path, default=Path("eval_out"), help="folder for eval.md, eval.json, eval.png")
    p.add_argument("--categories", type=Path, default=None, help="CSV name,category… (paper letters a–k allowed)")
    p.add_argument("--overlays", action="store_true", help="also write OUT/overlays/*.png (prediction red, truth blue)")
    _model_args(p)
    p.set_defaults(func=cmd_eval)

    p = bench.add_parser("perception", help="ms/frame of decode+resize+U-Net+TSM on a 1280x720 frame")
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--model", default=None)
    p.set_defaults(func=cmd_bench_perception)


def _resolve_split(data: Path | None, split: str) -> Path:
    from .dataset import default_data_dir

    if data is None:
        root = default_data_dir()
        if root is None:
            raise SystemExit("no --data given and ../shared/data/crdld_v1 is not there")
        data = root
    if (data / split / "image").is_dir():
        return data / split
    return data


def cmd_train(args: argparse.Namespace) -> int:
    import shutil

    from .train import TrainConfig, train

    data = args.data or [None]
    train_dirs = [_resolve_split(d, "train") for d in data]
    train_dir = train_dirs[0]
    val_dir = args.val
    if val_dir is None:
        for cand in (train_dir.parent / "test", train_dir / "test"):
            if (cand / "image").is_dir() and cand != train_dir:
                val_dir = cand
                break
    cfg = TrainConfig(
        train_dir=[str(d) for d in train_dirs], val_dir=str(val_dir) if val_dir else None, out_dir=str(args.out),
        epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, base_channels=args.base_channels,
        depth=args.depth, input_size=args.input_size, rgbd=args.rgbd, seed=args.seed, device=args.device,
        threads=args.threads, init=str(args.init) if args.init else None,
    )
    print(f"training on {', '.join(map(str, train_dirs))} (validation: {val_dir or 'none'}) → {args.out}", file=sys.stderr)
    best = train(cfg, resume=args.resume)
    print(json.dumps({k: best.get(k) for k in ("iou", "dtheta_mean_deg", "dlx2_mean_px", "detection_rate")}))
    if args.export:
        args.export.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(args.out / "best.pt", args.export)
        print(f"best checkpoint copied to {args.export}", file=sys.stderr)
    return 0


def iter_images(paths: list[Path]):
    """Explicit files always (so bad ones get reported); folders contribute their image files."""
    for p in paths:
        if p.is_dir():
            yield from sorted(q for q in p.rglob("*") if q.is_file() and q.suffix.lower() in IMAGE_SUFFIXES)
        else:
            yield p


def _load_detector(args: argparse.Namespace):
    from .detector import CropRowDetector
    from .model_io import ModelLoadError

    try:
        return CropRowDetector(args.model, args.device, tsm_from_args(args), args.threads)
    except ModelLoadError as exc:
        raise SystemExit(f"croprow: {exc}") from None


def detect_files(detector, files, overlays: Path | None = None, progress: bool = True):
    """Yield one JSON-ready record per file; bad files yield a record with an ``error`` field."""
    import cv2
    from tqdm import tqdm

    from .dataset import read_rgb
    from .detector import BadImageError
    from .overlay import draw_overlay

    if overlays:
        overlays.mkdir(parents=True, exist_ok=True)
    for path in tqdm(list(files), desc="detect", unit="img", disable=not progress, file=sys.stderr):
        rec: dict = {"image": str(path)}
        try:
            if not path.is_file():
                raise ValueError(f"{path}: no such file")
            rgb = read_rgb(path)
            det = detector.detect(rgb)
        except (ValueError, BadImageError, OSError) as exc:
            rec.update(lx1=None, lx2=None, theta_deg=None, confidence=0.0, anchor_fallback=None,
                       latency_ms=None, error=str(exc))
            yield rec
            continue
        rec.update(width=rgb.shape[1], height=rgb.shape[0], **det.to_record())
        if overlays:
            img = draw_overlay(rgb, det.prob, det.line, detector.tsm)
            cv2.imwrite(str(overlays / f"{path.stem}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        yield rec


def cmd_detect(args: argparse.Namespace) -> int:
    detector = _load_detector(args)
    out = sys.stdout if args.out == "-" else open(args.out, "w")
    n = bad = 0
    try:
        for rec in detect_files(detector, iter_images(args.paths), args.overlays):
            out.write(json.dumps(rec) + "\n")
            n += 1
            bad += "error" in rec
    finally:
        if out is not sys.stdout:
            out.close()
    print(f"{n} images, {bad} unreadable" + ("" if args.out == "-" else f" → {args.out}"), file=sys.stderr)
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    from .evaluate import evaluate_folder

    data = _resolve_split(args.data, "test")
    detector = None if args.pred else _load_detector(args)
    report = evaluate_folder(data, args.out, detector=detector, pred_path=args.pred,
                             categories_csv=args.categories, overlays=args.overlays)
    print(report["markdown"])
    print(f"written: {args.out}/eval.md, eval.json, eval.png, per_image.jsonl", file=sys.stderr)
    return 0


def cmd_bench_perception(args: argparse.Namespace) -> int:
    from .bench import bench_perception

    result = bench_perception(args.model, frames=args.frames)
    table = result.pop("table")
    print(json.dumps(result) if args.json else table)
    return 0
