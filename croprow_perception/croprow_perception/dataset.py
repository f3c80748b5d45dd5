"""CRDLD-style data folders (``image/``, ``label/``, optional ``depth/``) and augmentation."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")


@dataclass
class Sample:
    name: str
    image: np.ndarray  # HxWx3 uint8 RGB at the network size
    label: np.ndarray  # HxW uint8 {0,1} at the network size
    depth: np.ndarray | None = None  # HxW uint8


def default_data_dir() -> Path | None:
    """``../shared/data/crdld_v1`` seen from the project root, when present."""
    root = Path(__file__).resolve().parents[2]
    candidate = root.parent / "shared" / "data" / "crdld_v1"
    return candidate if candidate.is_dir() else None


def _numeric_key(path: Path) -> tuple:
    return (0, int(path.stem), "") if path.stem.isdigit() else (1, 0, path.stem)


def list_pairs(folder: Path) -> list[tuple[Path, Path, Path | None]]:
    """(image, label, depth-or-None) triples of a CRDLD-style folder, matched by file stem."""
    folder = Path(folder)
    img_dir, lab_dir, dep_dir = folder / "image", folder / "label", folder / "depth"
    if not img_dir.is_dir() or not lab_dir.is_dir():
        raise FileNotFoundError(f"{folder} is not a CRDLD-style folder: it needs image/ and label/ subfolders")
    labels = {p.stem: p for p in lab_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES}
    depths = {p.stem: p for p in dep_dir.iterdir()} if dep_dir.is_dir() else {}
    images = sorted((p for p in img_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES), key=_numeric_key)
    pairs = [(p, labels[p.stem], depths.get(p.stem)) for p in images if p.stem in labels]
    if not pairs:
        raise FileNotFoundError(f"{folder}: no image/label pairs with matching names")
    return pairs


def read_rgb(path: Path) -> np.ndarray:
    """Read an image file as RGB uint8; raises ValueError when it is not a readable image."""
    data = np.fromfile(str(path), dtype=np.uint8)
    if data.size == 0:
        raise ValueError(f"{path}: empty file")
    bgr = cv2.imdecode(data, cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"{path}: not a decodable image")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def read_label(path: Path, size: tuple[int, int] | None = None) -> np.ndarray:
    """Binary {0,1} label mask (white rows on black), optionally resized to (width, height)."""
    grey = cv2.imdecode(np.fromfile(str(path), dtype=np.uint8), cv2.IMREAD_GRAYSCALE)
    if grey is None:
        raise ValueError(f"{path}: not a decodable label image")
    if size is not None and (grey.shape[1], grey.shape[0]) != tuple(size):
        grey = cv2.resize(grey, tuple(size), interpolation=cv2.INTER_LINEAR)
    return (grey > 127).astype(np.uint8)


def load_folder(folder: Path, size: int, with_depth: bool = False, progress: bool = True) -> list[Sample]:
    """Load every pair of a folder into memory at the network resolution."""
    from tqdm import tqdm

    samples = []
    pairs = list_pairs(folder)
    for img_p, lab_p, dep_p in tqdm(pairs, desc=f"loading {Path(folder).name}", disable=not progress):
        img = cv2.resize(read_rgb(img_p), (size, size), interpolation=cv2.INTER_AREA)
        lab = read_label(lab_p, (size, size))
        depth = None
        if with_depth:
            if dep_p is None:
                raise FileNotFoundError(f"{img_p.name}: no depth image for an RGB-D model")
            depth = cv2.resize(read_rgb(dep_p)[..., 0], (size, size), interpolation=cv2.INTER_AREA)
        samples.append(Sample(img_p.stem, img, lab, depth))
    return samples


class Augmenter:
    """Photometric and mild geometric augmentation that keeps the central row central."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def __call__(self, img: np.ndarray, lab: np.ndarray, depth: np.ndarray | None = None):
        rng = self.rng
        h, w = lab.shape
        if rng.random() < 0.5:
            img, lab = img[:, ::-1], lab[:, ::-1]
            depth = depth[:, ::-1] if depth is not None else None
        if rng.random() < 0.7:  # small rotation / scale / shift about the bottom centre
            ang = rng.uniform(-8, 8)
            scale = rng.uniform(0.9, 1.15)
            m = cv2.getRotationMatrix2D((w / 2, h), ang, scale)
            m[0, 2] += rng.uniform(-0.06, 0.06) * w
            m[1, 2] += rng.uniform(-0.05, 0.05) * h
            img = cv2.warpAffine(np.ascontiguousarray(img), m, (w, h), borderMode=cv2.BORDER_REFLECT)
            lab = cv2.warpAffine(np.ascontiguousarray(lab), m, (w, h), flags=cv2.INTER_NEAREST)
            if depth is not None:
                depth = cv2.warpAffine(np.ascontiguousarray(depth), m, (w, h), borderMode=cv2.BORDER_REFLECT)
        img = img.astype(np.float32)
        # brightness / contrast / colour balance
        img = img * rng.uniform(0.6, 1.4) + rng.uniform(-30, 30)
        img = img * rng.uniform(0.85, 1.15, size=3)[None, None, :]
        grey = img.mean(axis=2, keepdims=True)
        img = grey + (img - grey) * rng.uniform(0.6, 1.4)
        if rng.random() < 0.4:  # a cast shadow: darken a random half-plane band
            yy, xx = np.mgrid[0:h, 0:w]
            a = rng.uniform(0, np.pi)
            d = np.cos(a) * (xx - w / 2) + np.sin(a) * (yy - h / 2)
            lo = rng.uniform(-0.5, 0.3) * w
            band = (d > lo) & (d < lo + rng.uniform(0.2, 0.8) * w)
            img[band] *= rng.uniform(0.35, 0.7)
        if rng.random() < 0.3:
            k = int(rng.choice([3, 5]))
            img = cv2.GaussianBlur(img, (k, k), 0)
        if rng.random() < 0.3:
            img = img + rng.normal(0, rng.uniform(2, 10), img.shape).astype(np.float32)
        img = np.clip(img, 0, 255).astype(np.uint8)
        return np.ascontiguousarray(img), np.ascontiguousarray(lab), (
            np.ascontiguousarray(depth) if depth is not None else None
        )
