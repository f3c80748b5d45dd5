"""Training configuration (no torch import, so the CLI can show its defaults without loading torch)."""
from __future__ import annotations

from dataclasses import dataclass

COLOUR_AUGMENTATIONS = ("mild", "wide")  # dataset.Augmenter's photometric ranges
GEOMETRIES = ("mild", "camera")  # dataset.Augmenter's geometric warps


@dataclass
class TrainConfig:
    train_dir: str | list[str]  # one folder or several (e.g. real + sim)
    val_dir: str | None
    out_dir: str
    epochs: int = 30
    batch_size: int = 12
    lr: float = 3e-3
    weight_decay: float = 1e-4
    pos_weight: float = 4.0  # BCE weight of row pixels (rows are ~6 % of the image)
    dice_weight: float = 1.0
    base_channels: int = 8
    depth: int = 4
    input_size: int = 256  # the input's side (its width with input_height)
    input_height: int = 0  # > 0: a non-square input, input_size wide (unet.UNetConfig.input_height)
    stem_stride: int = 1  # 2: no full-resolution level (unet.UNetConfig.stem_stride)
    seed: int = 0
    device: str = "auto"
    threads: int = 0  # 0 = torch default
    init: str | None = None  # start from this checkpoint's weights (fine-tuning)
    label_thin: int = 0  # px taken off each side of the training labels' rows at the network size (0 = as given)
    teachers: list[str] | None = None  # trained checkpoints whose mean row probability joins the labels as targets
    distill: float = 0.5  # with teachers: target = (1 − distill)·label + distill·their mean probability
    teacher_flip: bool = False  # each teacher also sees the batch mirrored left-right (its map mirrored back)
    row_erase: float = 0.0  # share of training images with stretches of row painted over (dataset.erase_rows)
    colour: str = "mild"  # the photometric augmentation's range (dataset.Augmenter): "mild" or "wide"
    geometry: str = "mild"  # the geometric augmentation (dataset.Augmenter): "mild" (image-plane) or "camera"
    # with a split manifest beside a data folder (splits.py): the part of each training folder trained on, and
    # the part of val_dir validated on (None: the whole folder)
    train_split: str | None = "train"
    val_split: str | None = None
