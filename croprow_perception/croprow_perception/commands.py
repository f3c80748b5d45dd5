"""User-facing verbs of the perception core: train, adapt, detect, eval, calibrate, bench perception|bag-detect, bag
detect (bench graph|transport, which run the node graph, are croprow_bringup's)."""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import fields
from pathlib import Path

from croprow_msgs_py.bags import IMAGE_TOPIC_HELP
from croprow_msgs_py.config import add_flags, from_flags
from croprow_msgs_py.errors import ConfigError
from croprow_msgs_py.plugins import Verbs, examples, renamed

from .detector import NetworkParams
from .ground.curve import CurveParams
from .ground.ground import MountParams
from .ros.bag_detect import OfflineParams
from .rowline.row_end import RowEndParams
from .rowline.tsm import TSMParams
from .segmentation.colour import ColourParams


def _thread_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--threads", type=int, default=None,
                   help="torch CPU threads (default: torch's); one instead whenever one runs the network faster "
                        "(a busy machine), unless --fixed-threads")
    p.add_argument("--fixed-threads", action="store_true", help="keep --threads whatever the frames' times")


def _checked_threads(args: argparse.Namespace) -> int | None:
    if args.threads is not None and args.threads < 1:
        raise ConfigError("--threads must be >= 1")
    return args.threads


def _model_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", default=None, help="checkpoint (default: the shipped default model, models/README.md)")
    p.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda")
    _thread_args(p)
    add_flags(p, TSMParams, "tsm", "Triangle Scan Method (positions are fractions of the image width)")
    add_flags(p, CurveParams, "curve", "the row as a curve on the ground")
    add_flags(p, RowEndParams, "row_end", "the end of the row (where its plants end)")
    add_flags(p, MountParams, "camera", "camera mount and field of view (image files carry no CameraInfo)")
    add_flags(p, ColourParams, "colour", "frames paler than the network's training frames")
    add_flags(p, NetworkParams, "network", "how the network is run on a frame")


def _labelled_data_arg(p: argparse.ArgumentParser) -> None:
    """``--data`` and ``--split`` of the verbs that score against labels."""
    p.add_argument("--data", type=Path, default=None,
                   help="folder with image/ and label/, or a data root with train/ and test/ and a split manifest; "
                        "default $CROPROW_DATA")
    p.add_argument("--split", choices=("val", "test"), default="val",
                   help="with a data root: val (default) scores the manifest's validation frames of train/ (the whole "
                        "frames, as the camera sees them and as test/ holds them), where every choice is made; test "
                        "scores test/, for a model's final report only")


def _scored_data(args: argparse.Namespace) -> tuple[Path, set[str] | None, bool]:
    """(folder, stems to keep or None, upright views only) for ``--data``/``--split``."""
    from .segmentation.dataset import data_root
    from .segmentation.splits import split_stems

    data = data_root(args.data)
    if not (data / "train" / "image").is_dir() and not (data / "test" / "image").is_dir():
        return data, None, False  # a plain labelled folder: all of it
    if args.split == "test":
        print(f"scoring the test split of {data}: a report, not a choice", file=sys.stderr)
        return data / "test", None, False
    keep = split_stems(data / "train", "val", views=("whole",))
    if keep is None:
        raise ConfigError(f"{data} has no split manifest: make one with 'croprow split --data {data}', or give "
                          "--split test for a final report")
    return data / "train", keep, False


def register(verbs: Verbs) -> None:
    from .segmentation.train_config import COLOUR_AUGMENTATIONS, GEOMETRIES, TrainConfig

    defaults = {f.name: f.default for f in fields(TrainConfig)}
    p = verbs.verb("train", help="train the crop-row U-Net on a CRDLD-style folder",
                   epilog=examples("croprow train --data ../shared/data/crdld_v1 --epochs 30 --out runs/mine "
                                   "--export my_model.pt",
                                   "croprow train --data my_field --init croprow_unet.pt --epochs 10 --out runs/ft"))
    p.add_argument("--data", type=Path, action="append", default=None,
                   help="folder with image/ and label/ (or with train/ and test/); repeat to mix data sets "
                        "(e.g. real + sim); default $CROPROW_DATA")
    p.add_argument("--val", type=Path, default=None,
                   help="validation folder (default: the validation part of DATA's split manifest, 'croprow split'); "
                        "images of a test split are refused")
    p.add_argument("--out", type=Path, default=Path("runs/train"), metavar="DIR",
                   help="run folder (checkpoints, history; default runs/train)")
    for name, kind in (("epochs", int), ("batch_size", int), ("lr", float), ("base_channels", int),
                       ("depth", int), ("input_size", int), ("input_height", int), ("stem_stride", int),
                       ("seed", int), ("threads", int),
                       ("label_thin", int), ("distill", float), ("row_erase", float)):
        p.add_argument(f"--{name.replace('_', '-')}", type=kind, default=defaults[name],
                       help=f"default {defaults[name]}")
    p.add_argument("--colour", choices=COLOUR_AUGMENTATIONS, default=defaults["colour"],
                   help="photometric augmentation: mild (white balance ±15 %%, saturation 0.6–1.4, as the shipped "
                        "models were trained) or wide (white balance ±25 %% in red and blue, saturation 0.25–1.5, a "
                        "tenth of the images grey, a third re-compressed as JPEG at quality 20–95)")
    p.add_argument("--geometry", choices=GEOMETRIES, default=defaults["geometry"],
                   help="geometric augmentation: mild (rotation ±8°, scale 0.9–1.15, shift in the image, as the "
                        "shipped models were trained) or camera (the ground as another forward camera sees it: "
                        "pitch ±10°, roll ±5°, height ±0.2 m, focal length ×0.8–1.25, heading ±8°, offset ±0.1 m)")
    p.add_argument("--device", default=defaults["device"], help="auto (CUDA when present), cpu, cuda")
    p.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    p.add_argument("--export", type=Path, default=None, metavar="FILE",
                   help="copy the --keep checkpoint here when done")
    p.add_argument("--keep", choices=("best", "final"), default="best",
                   help="which epoch --export copies: the best on the validation set (best.pt) or the last "
                        "(final.pt: no choice made on the validation set)")
    p.add_argument("--init", type=Path, default=None, help="start from this checkpoint (fine-tuning)")
    p.add_argument("--teacher", type=Path, action="append", default=None,
                   help="distil: a trained checkpoint whose row probabilities are blended into the targets by "
                        "--distill; repeat for several (their mean)")
    p.add_argument("--teacher-flip", action="store_true",
                   help="each teacher also sees the batch mirrored left-right, its probabilities mirrored back into "
                        "the mean: the targets of a flip-averaged teacher")
    p.set_defaults(func=cmd_train)

    p = verbs.verb("split", help="group a labelled data root's images into base frames by their content and write "
                                 "its split manifest (train / val / test / excluded)",
                   epilog=examples("croprow split --data ../shared/data/crdld_v1",
                                   "croprow split --data my_data --val-fraction 0.2 --out-file my_data/split.csv"))
    p.add_argument("--data", type=Path, default=None, help="data root with train/image (and test/image); default "
                                                           "$CROPROW_DATA")
    p.add_argument("--out-file", type=Path, default=None, metavar="FILE",
                   help="the manifest (default: DATA/split.csv, where the other verbs look for it)")
    renamed(p, "--out", "--out-file")
    p.add_argument("--val-fraction", type=float, default=0.25,
                   help="share of the training images (whole groups) held out for validation (default 0.25)")
    p.add_argument("--seed", type=int, default=0, help="which groups go to validation (default 0)")
    p.set_defaults(func=cmd_split)

    p = verbs.verb("soup", help="average the weights of networks fine-tuned from one checkpoint (e.g. several "
                                "--seed runs) into one model",
                   epilog=examples("croprow soup runs/a/final.pt runs/b/final.pt --out-file my_field_soup.pt"))
    p.add_argument("models", nargs="+", type=Path, help="checkpoints of one architecture")
    p.add_argument("--out-file", type=Path, required=True, metavar="FILE", help="the averaged checkpoint")
    renamed(p, "--out", "--out-file")
    p.set_defaults(func=cmd_soup)

    p = verbs.verb("detect", help="detect the central crop row in images",
                   epilog=examples("croprow detect tests/fixtures/field/image",
                                   "croprow detect tests/fixtures/field/image --out-file results.jsonl "
                                   "--overlays overlays"))
    p.add_argument("paths", nargs="+", type=Path, help="image files or folders")
    p.add_argument("--out-file", default="-", metavar="FILE", help="JSON-lines output file (default: stdout)")
    renamed(p, "--out", "--out-file")
    p.add_argument("--overlays", type=Path, default=None, metavar="DIR", help="write overlay PNGs to this folder")
    _model_args(p)
    p.set_defaults(func=cmd_detect)

    p = verbs.verb("eval", help="score detections against CRDLD label masks (paper metrics)",
                   epilog=examples("croprow eval --data tests/fixtures/field --out eval_out",
                                   "croprow eval --data ../shared/data/crdld_v1 --model my_model.pt "
                                   "--baseline eval_out --out eval_mine"))
    _labelled_data_arg(p)
    p.add_argument("--pred", type=Path, default=None, help="results.jsonl from 'croprow detect' (default: run it)")
    p.add_argument("--out", type=Path, default=Path("eval_out"), metavar="DIR",
                   help="folder for eval.md, eval.json, eval.png (default eval_out)")
    p.add_argument("--categories", type=Path, default=None, help="CSV name,category… (paper letters a–k allowed)")
    p.add_argument("--overlays", action="store_true", help="also write OUT/overlays/*.png (prediction red, truth blue)")
    p.add_argument("--baseline", type=Path, default=None,
                   help="another croprow eval folder (or its per_image.jsonl) on the same images: report the paired "
                        "difference to it with its bootstrap interval")
    p.add_argument("--block", default="auto",
                   help="the intervals' bootstrap resamples runs of this many consecutive images (frames of a drive "
                        "or a bag are not independent); 1: single images; auto (default): from the errors' "
                        "autocorrelation")
    _model_args(p)
    p.set_defaults(func=cmd_eval)

    p = verbs.verb("robustness", help="the paper's metrics under image corruptions (blur, JPEG, noise, dusk, white "
                                      "balance …), each paired with the clean frames",
                   epilog=examples("croprow robustness --data ../shared/data/crdld_v1 --out robustness_out",
                                   "croprow robustness --data tests/fixtures/field --corruption jpeg:20 "
                                   "--corruption motion-blur:9 --out robustness_jpeg"))
    _labelled_data_arg(p)
    p.add_argument("--out", type=Path, default=Path("robustness_out"), metavar="DIR",
                   help="folder for robustness.md, robustness.json, robustness.png, examples.jpg")
    p.add_argument("--corruption", action="append", default=None, metavar="KIND:P[/P2/P3]",
                   help="a condition, repeat for several (default: a standard set); kinds: motion-blur:PX, "
                        "defocus:SIGMA_PX, jpeg:QUALITY, noise:SIGMA, exposure:GAIN, fog:AMOUNT, saturation:FACTOR, "
                        "white-balance:R/G/B, resolution:FACTOR (px of a 512 px wide frame)")
    p.add_argument("--block", default="auto", help="the bootstrap's runs of consecutive frames (as croprow eval)")
    _model_args(p)
    p.set_defaults(func=cmd_robustness)

    p = verbs.verb("adapt", help="fine-tune the network on unlabelled frames of your field (a folder of images or a "
                                 "bag) by self-training on its own confident, mirror-consistent lines",
                   epilog=examples("croprow adapt my_field_frames --out-file my_field.pt",
                                   "croprow adapt field_run --image-topic /camera/camera/color/image_raw/compressed "
                                   "--out-file my_field.pt"))
    p.add_argument("frames", type=Path, help="a folder of images (a CRDLD-style folder: its image/) or a rosbag2 bag")
    p.add_argument("--out-file", type=Path, required=True, metavar="FILE",
                   help="the adapted model file (a report .adapt.json/.adapt.md beside it); never a shipped model")
    renamed(p, "--out", "--out-file")
    p.add_argument("--model", default=None, help="the model adapted (default: the shipped default model); its input "
                                                 "size is kept")
    p.add_argument("--image-topic", default=None, help="a bag's colour image topic (default: its only image topic)")
    p.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's)")
    _adapt_flags(p)
    p.set_defaults(func=cmd_adapt)

    bench = verbs.group("bench", help="benchmarks that print figures")
    p = bench.add_parser("perception", help="ms/frame of decode+resize+U-Net+TSM on a 1280x720 frame",
                         epilog=examples("croprow bench perception",
                                         "croprow bench perception --frames 100 --model a.pt --model b.pt --json"))
    p.add_argument("--frames", type=int, default=60, help="frames timed (default 60)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--model", action="append", default=None,
                   help="checkpoint (default: the shipped one); repeat to compare models, timed interleaved")
    p.add_argument("--flip-average", action="store_true",
                   help="also time each model with network.flip_average on (the mirrored frame too), interleaved")
    p.add_argument("--stream", type=Path, default=None,
                   help="also time the path over these frames (a CRDLD folder's test split, or a folder of images), "
                        "each sent as a 1280x720 JPEG: median, p90, mean and the frames that took the mirror pass")
    p.set_defaults(func=cmd_bench_perception)

    b = bench.add_parser("bag-detect", help="frames/s of 'croprow bag detect' on a bag: one frame at a time against "
                                            "the batched defaults (or a sweep), interleaved, medians",
                         epilog=examples("croprow bench bag-detect stream_bag --make-from tests/fixtures/field/image",
                                         "croprow bench bag-detect stream_bag --runs 3 --sweep 1,16/1,2/1x2"))
    b.add_argument("bag", type=Path, help="the bag (written first with --make-from)")
    b.add_argument("--make-from", type=Path, default=None, metavar="IMAGES",
                   help="first write BAG from this folder of images (a CRDLD split's, cycled), each as a 1280x720 "
                        "JPEG q80, as 'bench perception --stream' sends them")
    b.add_argument("--make-frames", type=int, default=430, help="frames of the bag --make-from writes")
    b.add_argument("--runs", type=int, default=5, help="runs of each way")
    b.add_argument("--sweep", nargs="?", const="", default=None, metavar="B,../D,../WxT,..",
                   help="also every batch size × decoding threads × network workers x torch threads each (fixed "
                        "counts; default 1,4,16,32/1,2/1x2,1x1,2x1)")
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=cmd_bench_bag_detect)

    from .ros.calibrate_io import add_args as add_calibrate_args

    c = verbs.verb("calibrate", help="measure the camera's height and pitch with its IMU and aligned depth (robot "
                                     "standing on level ground) and write the camera.* parameter file",
                   description="From the live topics (--duration of them) or a bag (--bag). Pitch and roll from "
                               "gravity in the IMU, height from the ground plane in the aligned depth; refuses when "
                               "the robot moves or the ground is not in view. See docs/user/calibration.md.",
                   epilog=examples("croprow calibrate --odom-topic /a200_0000/platform/odom "
                                   "--out-file camera_calibration.yaml",
                                   "croprow calibrate --bag standing_bag --skip 2 --duration 3"))
    add_calibrate_args(c)
    c.set_defaults(func=cmd_calibrate)

    q = verbs.group("bag", help="rosbag2 tools: record, info, replay, detect").add_parser(
        "detect", help="offline perception on every image of a bag → new bag + summary",
        epilog=examples("croprow bag detect bags/husky_d435i --out husky_lines",
                        "croprow bag detect my_bags --out my_lines --track --overlays"))
    q.add_argument("bag", type=Path, help="a bag, or a folder of bags (each bag in it is run)")
    q.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="output bag folder (for a folder of bags: the folder that gets one output bag each)")
    q.add_argument("--image-topic", "--topic", dest="topic", default=None, metavar="TOPIC", help=IMAGE_TOPIC_HELP)
    q.add_argument("--overlays", action="store_true", help="also write the debug overlay topic")
    q.add_argument("--storage", choices=["mcap", "sqlite3"], default=None, help="default: as the input")
    q.add_argument("--model", default=None, help="checkpoint (default: the shipped default model)")
    _thread_args(q)
    q.add_argument("--track", action="store_true",
                   help="gate each frame's row against the last frames' row, as the live node does (track.* "
                        "defaults; column 'track' says what was done); default: every frame on its own")
    add_flags(q, ColourParams, "colour", "frames paler than the network's training frames, or with less blue")
    add_flags(q, NetworkParams, "network", "how the network is run on a frame")
    add_flags(q, OfflineParams, "offline", "batches and decoding threads (the same lines whatever they are)")
    q.set_defaults(func=cmd_bag_detect)


def cmd_calibrate(args: argparse.Namespace) -> int:
    from .ros.calibrate_io import cmd_calibrate as run

    return run(args)


def _split(data: Path | None, split: str) -> Path:
    """DATA/split when DATA holds one (a CRDLD root), else DATA itself."""
    from .segmentation.dataset import data_root

    data = data_root(data)
    return data / split if (data / split / "image").is_dir() else data


def cmd_train(args: argparse.Namespace) -> int:
    import shutil

    from .segmentation.splits import split_stems
    from .segmentation.train import train
    from .segmentation.train_config import TrainConfig

    train_dirs = [_split(d, "train") for d in (args.data or [None])]
    val_dir, val_split = args.val, None
    if val_dir is None and split_stems(train_dirs[0], "val") is not None:
        val_dir, val_split = train_dirs[0], "val"  # the manifest's validation part of the first folder
    if val_dir is None:
        print("warning: no validation images (no split manifest beside the data: make one with 'croprow split', "
              "or give --val); the last epoch is kept", file=sys.stderr)
    cfg = TrainConfig(
        train_dir=[str(d) for d in train_dirs], val_dir=str(val_dir) if val_dir else None, out_dir=str(args.out),
        epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, base_channels=args.base_channels,
        depth=args.depth, input_size=args.input_size, input_height=args.input_height,
        stem_stride=args.stem_stride, seed=args.seed, device=args.device,
        threads=args.threads, init=str(args.init) if args.init else None, label_thin=args.label_thin,
        teachers=[str(t) for t in args.teacher] if args.teacher else None, distill=args.distill,
        teacher_flip=args.teacher_flip, row_erase=args.row_erase, colour=args.colour, geometry=args.geometry,
        val_split=val_split,
    )
    print(f"training on {', '.join(map(str, train_dirs))} (validation: {val_dir or 'none'}"
          f"{f', its {val_split} part' if val_split else ''}) → {args.out}", file=sys.stderr)
    best = train(cfg, resume=args.resume)
    print(json.dumps({k: best.get(k) for k in ("iou", "dtheta_mean_deg", "dlx2_mean_px", "detection_rate")}))
    if args.export:
        args.export.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(args.out / f"{args.keep}.pt", args.export)
        print(f"{args.keep} checkpoint copied to {args.export}", file=sys.stderr)
    return 0


def cmd_split(args: argparse.Namespace) -> int:
    from .segmentation.dataset import data_root
    from .segmentation.splits import build_manifest, counts, write_manifest

    if not 0.0 < args.val_fraction < 1.0:
        raise ConfigError(f"--val-fraction must be within (0, 1), got {args.val_fraction}")
    data = data_root(args.data)
    if not (data / "train" / "image").is_dir():
        raise ConfigError(f"{data}: a data root needs train/image (and test/image for the test split)")
    entries = build_manifest(data, args.val_fraction, args.seed)
    out = args.out_file or data / "split.csv"
    write_manifest(entries, out)
    for split, c in counts(entries).items():
        print(f"{split:9s} {c['images']:5d} images in {c['groups']:4d} groups")
    print(f"written: {out}", file=sys.stderr)
    return 0


def cmd_soup(args: argparse.Namespace) -> int:
    from .segmentation.model_io import load_checkpoint, save_checkpoint
    from .segmentation.train import soup

    loaded = [load_checkpoint(p) for p in args.models]
    extra = dict(loaded[0][1], soup_of=[str(p) for p in args.models])
    save_checkpoint(args.out_file, soup([m for m, _ in loaded]), extra)
    print(f"the mean of {len(loaded)} models written to {args.out_file}", file=sys.stderr)
    return 0


def iter_images(paths: list[Path]):
    """Explicit files always (so bad ones get reported); folders contribute their image files."""
    from .segmentation.dataset import IMAGE_SUFFIXES

    for p in paths:
        if p.is_dir():
            yield from sorted(q for q in p.rglob("*") if q.is_file() and q.suffix.lower() in IMAGE_SUFFIXES)
        else:
            yield p


def _load_detector(args: argparse.Namespace):
    from .detector import CropRowDetector, DetectorConfig

    return CropRowDetector(DetectorConfig(
        model_path=args.model, device=args.device, threads=_checked_threads(args),
        adaptive_threads=not args.fixed_threads, tsm=from_flags(args, TSMParams, "tsm"),
        curve=from_flags(args, CurveParams, "curve"), mount=from_flags(args, MountParams, "camera"),
        row_end=from_flags(args, RowEndParams, "row_end"), colour=from_flags(args, ColourParams, "colour"),
        network=from_flags(args, NetworkParams, "network")))


def detect_files(detector, files, overlays: Path | None = None, progress: bool = True):
    """Yield one record per file (``CropRowLine.record()`` + ``image``, + ``colourless``, ``colour_gain``,
    ``blue_gain`` or ``mirrored`` as ``detector.frame_notes`` says; ``error`` for a bad file)."""
    import cv2
    from tqdm import tqdm

    from croprow_msgs_py.errors import DataError

    from .detector import frame_notes
    from .rowline.overlay import draw_detection
    from .segmentation.dataset import read_rgb

    if overlays:
        overlays.mkdir(parents=True, exist_ok=True)
    for path in tqdm(list(files), desc="detect", unit="img", disable=not progress, file=sys.stderr):
        try:
            rgb = read_rgb(path)
            det = detector.detect(rgb)
        except DataError as exc:
            yield {"image": str(path), "found": False, "lx1": None, "lx2": None, "error": str(exc)}
            continue
        yield {"image": str(path), **det.to_line().record(), **frame_notes(detector, det, rgb)}
        if overlays:
            img = draw_detection(rgb, det, detector.tsm)
            cv2.imwrite(str(overlays / f"{path.stem}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))


def cmd_detect(args: argparse.Namespace) -> int:
    # refused before the model loads; a mistyped folder is not created behind the user's back
    if args.out_file != "-" and not Path(args.out_file).parent.is_dir():
        raise ConfigError(f"--out-file {args.out_file}: folder {Path(args.out_file).parent} does not exist")
    detector = _load_detector(args)
    out = sys.stdout if args.out_file == "-" else open(args.out_file, "w")
    n = bad = 0
    try:
        for rec in detect_files(detector, iter_images(args.paths), args.overlays):
            out.write(json.dumps(rec) + "\n")
            n += 1
            bad += "error" in rec
    finally:
        if out is not sys.stdout:
            out.close()
    print(f"{n} images, {bad} unreadable" + ("" if args.out_file == "-" else f" → {args.out_file}"), file=sys.stderr)
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    from .evaluation.evaluate import evaluate_folder, load_baseline

    data, keep, upright = _scored_data(args)
    block = _block(args.block)
    baseline = load_baseline(args.baseline) if args.baseline else None  # a bad one fails before the model loads
    detector = None if args.pred else _load_detector(args)
    report = evaluate_folder(data, args.out, detector=detector, pred_path=args.pred, categories_csv=args.categories,
                             overlays=args.overlays, baseline=baseline, baseline_name=str(args.baseline),
                             block=block, keep=keep, upright_only=upright)
    print(report["markdown"])
    print(f"written: {args.out}/eval.md, eval.json, eval.png, per_image.jsonl", file=sys.stderr)
    return 0


def cmd_robustness(args: argparse.Namespace) -> int:
    from .evaluation.corruptions import DEFAULT_SPECS, parse
    from .evaluation.robustness import evaluate_robustness

    data, keep, upright = _scored_data(args)
    block = _block(args.block)
    corruptions = [parse(spec) for spec in (args.corruption or DEFAULT_SPECS)]  # a bad one before the model loads
    report = evaluate_robustness(data, args.out, _load_detector(args), corruptions, block=block, keep=keep,
                                 upright_only=upright)
    print(report["markdown"])
    print(f"written: {args.out}/robustness.md, robustness.json, robustness.png, examples.jpg", file=sys.stderr)
    return 0


def _block(text: str) -> int | None:
    """``--block``: None for auto, else a whole number of images ≥ 1."""
    if text == "auto":
        return None
    if not text.isdigit() or int(text) < 1:
        raise ConfigError(f"--block must be auto or a whole number of images >= 1, not {text!r}")
    return int(text)


def _adapt_flags(p: argparse.ArgumentParser) -> None:
    """One flag a field of adapt.AdaptParams, named as the field (``--min-confidence``), checked by it."""
    from croprow_msgs_py.config import describe

    from .segmentation.adapt import AdaptParams

    for s in describe(AdaptParams):
        p.add_argument(f"--{s.name.replace('_', '-')}", dest=f"adapt_{s.name}", default=None, metavar="VALUE",
                       help=f"{s.doc} (default {s.default})")


def cmd_adapt(args: argparse.Namespace) -> int:
    from .segmentation.adapt import AdaptParams, adapt, report_paths

    params = from_flags(args, AdaptParams, "adapt")
    report = adapt(args.frames, args.out_file, args.model, params, args.image_topic, args.device,
                   _checked_threads(args))
    b, a = report["before"], report["after"]
    print(json.dumps({k: report[k] for k in ("frames_seen", "frames_read")} |
                     {"pseudo_labels": [r["pseudo_labels"] for r in report["rounds"]], "refused": b["refused"],
                      "mean_confidence": [b["mean_confidence"], a["mean_confidence"]],
                      "mirror_agreement": [b["mirror_agreement"], a["mirror_agreement"]]}))
    js, md = report_paths(args.out_file)
    print(f"written: {args.out_file}, {js}, {md}", file=sys.stderr)
    return 0


def cmd_bench_perception(args: argparse.Namespace) -> int:
    from .evaluation.bench import bench_perception

    if args.frames < 1:
        raise ConfigError("--frames must be at least 1")
    from .evaluation.bench import stream_jpegs

    stream = stream_jpegs(_split(args.stream, "test")) if args.stream else None
    return _print_result(bench_perception(args.model, frames=args.frames, flip_average=args.flip_average,
                                          stream=stream), args.json)


def _print_result(result: dict, as_json: bool) -> int:
    table = result.pop("table")
    print(json.dumps(result) if as_json else table)
    return 0


def cmd_bench_bag_detect(args: argparse.Namespace) -> int:
    from .ros.bag_bench import ONE_AT_A_TIME, bench_bag_detect, default_way, make_stream_bag, parse_sweep

    ways = [ONE_AT_A_TIME, default_way()] + (parse_sweep(args.sweep) if args.sweep is not None else [])
    if args.make_from is not None:
        if args.make_frames < 1:
            raise ConfigError("--make-frames must be at least 1")
        make_stream_bag(args.bag, _split(args.make_from, "test"), args.make_frames)
        print(f"wrote {args.bag}", file=sys.stderr)
    return _print_result(bench_bag_detect(args.bag, ways, args.runs, log=sys.stderr), args.json)


def cmd_bag_detect(args: argparse.Namespace) -> int:
    from .detector import CropRowDetector, DetectorConfig
    from .ros.bag_detect import NETWORK_THREADS, OfflineParams, detect_bags

    offline = from_flags(args, OfflineParams, "offline")  # a bad flag before the model loads
    detector = CropRowDetector(DetectorConfig(
        model_path=args.model, threads=_checked_threads(args) or NETWORK_THREADS,
        adaptive_threads=not args.fixed_threads, colour=from_flags(args, ColourParams, "colour"),
        network=from_flags(args, NetworkParams, "network")))
    s = detect_bags(args.bag, args.out, args.topic, args.overlays, detector, args.storage, track=args.track,
                    offline=offline)
    print(json.dumps(s, indent=1))
    if s["colourless_frames"]:
        print(f"warning: {s['colourless_frames']} of {s['frames']} frames carry no colour (a mono stream or grey "
              "images): the network finds rows by their colour", file=sys.stderr)
    if s["pale_frames"]:
        print(f"note: {s['pale_frames']} of {s['frames']} frames had less colour than the network's training frames "
              "and had it scaled up (colour.floor; the .jsonl's colour_gain): check the camera's saturation and "
              "exposure", file=sys.stderr)
    bags = f" in {len(s['bags'])} bags" if "bags" in s else ""
    print(f"{s['frames']} frames{bags} at {s['frames_per_s']:.1f} frames/s; rows found in {s['rows_found']}; "
          f"{s['bad_frames']} bad; written {args.out} (+ .jsonl, .csv, .png{' for each bag' if bags else ''})",
          file=sys.stderr)
    return 0
