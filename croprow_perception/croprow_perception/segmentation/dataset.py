"""CRDLD-style data folders (``image/`` and ``label/``) and augmentation."""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from croprow_msgs_py.errors import DataError

from ..ground.ground import GroundCamera, MountParams
from .train_config import COLOUR_AUGMENTATIONS, GEOMETRIES

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")  # what cv2.imread reads here
DATA_ENV = "CROPROW_DATA"  # a CRDLD-style data root (with train/ and test/) when --data is not given


@dataclass
class Sample:
    name: str
    image: np.ndarray  # HxWx3 uint8 RGB at the network size
    label: np.ndarray  # HxW uint8 {0,1} at the network size


def data_root(given: Path | None) -> Path:
    """The data folder: ``given``, else $CROPROW_DATA; DataError naming both when neither is set."""
    if given is not None:
        return Path(given)
    env = os.environ.get(DATA_ENV)
    if not env:
        raise DataError(f"no data folder: give --data DIR or set {DATA_ENV} (e.g. {DATA_ENV}=../shared/data/crdld_v1)")
    return Path(env)


def _numeric_key(path: Path) -> tuple:
    return (0, int(path.stem), "") if path.stem.isdigit() else (1, 0, path.stem)


def list_pairs(folder: Path, keep: set[str] | None = None) -> list[tuple[Path, Path]]:
    """(image, label) pairs of a CRDLD-style folder, matched by file stem; ``keep``: only these stems (a
    split of the folder, ``splits.split_stems``)."""
    folder = Path(folder)
    img_dir, lab_dir = folder / "image", folder / "label"
    if not img_dir.is_dir() or not lab_dir.is_dir():
        raise DataError(f"{folder} is not a CRDLD-style folder: it needs image/ and label/ subfolders")
    labels = {p.stem: p for p in lab_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES}
    images = sorted((p for p in img_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES), key=_numeric_key)
    pairs = [(p, labels[p.stem]) for p in images if p.stem in labels and (keep is None or p.stem in keep)]
    if not pairs:
        raise DataError(f"{folder}: no image/label pairs with matching names")
    return pairs


def read_rgb(path: Path) -> np.ndarray:
    """Read an image file as RGB uint8; raises DataError when it is not a readable image."""
    try:
        data = np.fromfile(str(path), dtype=np.uint8)
    except OSError as exc:
        raise DataError(f"{path}: {exc.strerror or exc}") from None
    if data.size == 0:
        raise DataError(f"{path}: empty file")
    bgr = cv2.imdecode(data, cv2.IMREAD_COLOR)
    if bgr is None:
        raise DataError(f"{path}: not a decodable image")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def read_label(path: Path, size: tuple[int, int] | None = None) -> np.ndarray:
    """Binary {0,1} label mask (white rows on black), optionally resized to (width, height)."""
    grey = cv2.imdecode(np.fromfile(str(path), dtype=np.uint8), cv2.IMREAD_GRAYSCALE)
    if grey is None:
        raise DataError(f"{path}: not a decodable label image")
    if size is not None and (grey.shape[1], grey.shape[0]) != tuple(size):
        grey = cv2.resize(grey, tuple(size), interpolation=cv2.INTER_LINEAR)
    return (grey > 127).astype(np.uint8)


def thin_label(label: np.ndarray, px: int) -> np.ndarray:
    """The label with every horizontal run of row pixels shortened by ``px`` at each end (never below
    one pixel, kept at the run's centre): thinner targets around the same centre line (CRDLD v1's lines
    are ≈ 11 px wide at 512, the paper's own labels 6 px)."""
    if px <= 0:
        return label
    out = np.zeros_like(label)
    padded = np.zeros((label.shape[0], label.shape[1] + 2), np.int8)
    padded[:, 1:-1] = label > 0
    step = np.diff(padded, axis=1)
    rows, starts = np.nonzero(step == 1)  # run starts (column of the first row pixel)
    _, ends = np.nonzero(step == -1)  # one past each run's last pixel, in the same (row, column) order
    lo = np.minimum(starts + px, (starts + ends - 1) // 2)
    hi = np.maximum(ends - px, lo + 1)
    for r, a, b in zip(rows, lo, hi):
        out[r, a:b] = 1
    return out


def load_folder(folder: Path, size: tuple[int, int], progress: bool = True,
                keep: set[str] | None = None) -> list[Sample]:
    """Load every pair of a folder (``keep``: of these stems) into memory at the network resolution
    ``size`` (width, height)."""
    from tqdm import tqdm

    samples = []
    pairs = list_pairs(folder, keep)
    for img_p, lab_p in tqdm(pairs, desc=f"loading {Path(folder).name}", disable=not progress):
        img = cv2.resize(read_rgb(img_p), size, interpolation=cv2.INTER_AREA)
        samples.append(Sample(img_p.stem, img, read_label(lab_p, size)))
    return samples


def erase_rows(img: np.ndarray, lab: np.ndarray, rng: np.random.Generator, patches: int = 2) -> np.ndarray:
    """``img`` with up to ``patches`` stretches of row in its lower 65 % painted over by the soil beside
    them (the same image rows, shifted sideways to where the label has no row), the label unchanged: the
    row as a field shows it where plants are missing or tiny — the frames where both shipped networks
    lose the central row near the robot and the line follows its far end (CRDLD test frames 111, 113,
    114, 120, 122 and 123 are such frames)."""
    h, w = lab.shape
    out = img.copy()
    for _ in range(int(rng.integers(1, patches + 1))):
        ph = max(2, int(rng.uniform(0.08, 0.3) * h))
        pw = max(2, int(rng.uniform(0.04, 0.1) * w))
        y0 = int(rng.integers(int(0.35 * h), h - ph + 1))
        ys, xs = np.nonzero(lab[y0:y0 + ph])
        if xs.size == 0:
            continue
        x0 = int(np.clip(xs[rng.integers(xs.size)] - pw // 2, 0, w - pw))
        for dx in rng.permutation(np.arange(-3 * pw, 3 * pw + 1)):
            a = x0 + int(dx)
            if abs(dx) >= pw and 0 <= a <= w - pw and not lab[y0:y0 + ph, a:a + pw].any():
                out[y0:y0 + ph, x0:x0 + pw] = img[y0:y0 + ph, a:a + pw]
                break
    return out


@dataclass(frozen=True)
class CameraPerturbation:
    """How a training frame's camera differs from the nominal mount (``ground.MountParams``): the mount
    (pitch, roll, height, focal length) and the robot's pose on the rows (heading, sideways offset)."""

    pitch_deg: float = 0.0  # added to the mount's pitch: > 0 looks further up
    roll_deg: float = 0.0  # about the optical axis: > 0 turns the image content clockwise
    height_m: float = 0.0  # added to the camera's height above the ground
    focal_scale: float = 1.0  # focal length × this (> 1: a narrower field of view)
    yaw_deg: float = 0.0  # the robot turned left by this (rows lean the other way)
    lateral_m: float = 0.0  # the robot moved left by this (rows move right)


def _intrinsics(cam: GroundCamera) -> np.ndarray:
    return np.array([[cam.fx, 0.0, cam.cx], [0.0, cam.fy, cam.cy], [0.0, 0.0, 1.0]])


def camera_homography(width: int, height: int, p: CameraPerturbation,
                      mount: MountParams = MountParams()) -> np.ndarray:
    """3x3 homography from a frame of the nominal camera (``mount``, the field of view at ``width`` ×
    ``height``: a squeezed 16:9 frame has non-square pixels, as CRDLD's) to the same ground seen by the
    perturbed camera. Pitch, roll and focal length turn or zoom the camera about its centre: a homography
    for the whole scene. A change of height and of the robot's pose moves the camera: only points on the
    ground plane map right, and plants, which stand above it, are slightly misplaced (more the nearer
    and taller they are)."""
    nominal = GroundCamera.from_fov(width, height, mount)
    moved = GroundCamera(width, height, nominal.fx * p.focal_scale, nominal.fy * p.focal_scale, nominal.cx,
                         nominal.cy, replace(mount, height_m=mount.height_m + p.height_m,
                                             pitch_deg=mount.pitch_deg + p.pitch_deg))
    # four pixels that see the ground in the nominal frame (its lower half), their ground points in the moved
    # robot's frame, and where the moved camera sees them: a plane's image is fixed by four points
    u = np.array([0.0, width - 1.0, 0.0, width - 1.0])
    v = np.array([height - 1.0, height - 1.0, (height - 1) / 2, (height - 1) / 2])
    x, y = nominal.pixel_to_ground(u, v)
    yaw = math.radians(p.yaw_deg)
    y = y - p.lateral_m
    x, y = math.cos(yaw) * x + math.sin(yaw) * y, -math.sin(yaw) * x + math.cos(yaw) * y
    mu, mv = moved.ground_to_pixel(x, y)
    if not np.all(np.isfinite(mu) & np.isfinite(mv)):
        raise ValueError(f"camera perturbation {p} does not see the nominal frame's ground")
    ground = cv2.getPerspectiveTransform(np.stack([u, v], 1).astype(np.float32),
                                         np.stack([mu, mv], 1).astype(np.float32)).astype(np.float64)
    k = _intrinsics(moved)
    c, s = math.cos(math.radians(p.roll_deg)), math.sin(math.radians(p.roll_deg))
    roll = k @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.linalg.inv(k)
    h = roll @ ground
    return h / h[2, 2]


def _run_width_px(lab: np.ndarray) -> float:
    """Median length of the label's horizontal runs of row pixels (0 without any)."""
    padded = np.zeros((lab.shape[0], lab.shape[1] + 2), np.int8)
    padded[:, 1:-1] = lab > 0
    step = np.diff(padded, axis=1)
    starts, ends = np.nonzero(step == 1)[1], np.nonzero(step == -1)[1]
    return float(np.median(ends - starts)) if starts.size else 0.0


def warp_ground(img: np.ndarray, lab: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Image and label warped by the homography ``h`` (``camera_homography``): the image bilinear, the
    label nearest-neighbour and thinned back to its width when the warp magnified it. Pixels beyond the
    nominal frame's edges take the image mirrored there (as the mild warp's border) and no row; pixels at
    or above the new horizon (no ground) take the frame's top row and no row."""
    rows, cols = lab.shape
    vv, uu = np.mgrid[0:rows, 0:cols]
    inv = np.linalg.inv(h)
    src = inv @ np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)]).astype(np.float64)
    sign = np.sign((inv @ np.array([(cols - 1) / 2, rows - 1.0, 1.0]))[2])  # the bottom centre sees the ground
    ground = src[2] * sign > 1e-9
    with np.errstate(divide="ignore", invalid="ignore"):
        mx = np.where(ground, src[0] / src[2], uu.ravel()).reshape(rows, cols).astype(np.float32)
        my = np.where(ground, src[1] / src[2], 0.0).reshape(rows, cols).astype(np.float32)
    out_img = cv2.remap(np.ascontiguousarray(img), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    out_lab = cv2.remap(np.ascontiguousarray(lab), mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                        borderValue=0)
    out_lab[~ground.reshape(rows, cols)] = 0
    wider = (_run_width_px(out_lab) - _run_width_px(lab)) / 2
    if wider >= 1:
        out_lab = thin_label(out_lab, int(round(wider)))
    return out_img, out_lab


def draw_perturbation(rng: np.random.Generator) -> CameraPerturbation:
    """A forward camera as other robots mount it: pitch ±10°, roll ±5°, height ±0.2 m, focal length
    ×0.8–1.25 (log-uniform), and the robot up to 8° off the rows' heading and 0.1 m off their centre (as
    far as the mild warp turns and shifts a frame)."""
    return CameraPerturbation(pitch_deg=rng.uniform(-10, 10), roll_deg=rng.uniform(-5, 5),
                              height_m=rng.uniform(-0.2, 0.2), focal_scale=math.exp(rng.uniform(math.log(0.8),
                                                                                                 math.log(1.25))),
                              yaw_deg=rng.uniform(-8, 8), lateral_m=rng.uniform(-0.1, 0.1))


class Augmenter:
    """Photometric and mild geometric augmentation that keeps the central row central. ``student``
    makes the network's own view of an augmented image, beside the one the teachers see: with
    ``row_erase`` > 0 that share of images has stretches of row painted over (``erase_rows``); with
    ``colour`` "wide" each also gets a strong colour cast and some a JPEG re-compression
    (``wide_colour``), so that a teacher's probabilities on the image as the camera meant it are the
    target for the image as a drifting camera shows it. ``geometry`` "camera" replaces the mild warp
    (rotation, scale and shift in the image) by the ground seen from another mount and pose
    (``draw_perturbation``, ``warp_ground``); it assumes every frame is the nominal camera's whole
    frame, which CRDLD's rotated and cropped views are not (for them it is still a plausible perspective
    warp). "mild" draws exactly what the shipped models were trained with."""

    def __init__(self, rng: np.random.Generator, row_erase: float = 0.0, colour: str = "mild",
                 geometry: str = "mild") -> None:
        if colour not in COLOUR_AUGMENTATIONS:
            raise ValueError(f"colour augmentation must be mild or wide, got {colour!r}")
        if geometry not in GEOMETRIES:
            raise ValueError(f"geometric augmentation must be mild or camera, got {geometry!r}")
        self.rng = rng
        self.row_erase = row_erase
        self.colour = colour
        self.geometry = geometry

    def student(self, img: np.ndarray, lab: np.ndarray) -> np.ndarray:
        """The student's view of an augmented image: ``img`` itself (nothing drawn from the stream), or
        it with rows painted over (with probability ``row_erase``) and, with ``colour`` wide, recoloured."""
        if self.row_erase and self.rng.random() < self.row_erase:
            img = erase_rows(img, lab, self.rng)
        return wide_colour(img, self.rng) if self.colour == "wide" else img

    def __call__(self, img: np.ndarray, lab: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rng = self.rng
        h, w = lab.shape
        if rng.random() < 0.5:
            img, lab = img[:, ::-1], lab[:, ::-1]
        if self.geometry == "camera":
            if rng.random() < 0.7:
                img, lab = warp_ground(img, lab, camera_homography(w, h, draw_perturbation(rng)))
        elif rng.random() < 0.7:  # small rotation / scale / shift about the bottom centre
            ang = rng.uniform(-8, 8)
            scale = rng.uniform(0.9, 1.15)
            m = cv2.getRotationMatrix2D((w / 2, h), ang, scale)
            m[0, 2] += rng.uniform(-0.06, 0.06) * w
            m[1, 2] += rng.uniform(-0.05, 0.05) * h
            img = cv2.warpAffine(np.ascontiguousarray(img), m, (w, h), borderMode=cv2.BORDER_REFLECT)
            lab = cv2.warpAffine(np.ascontiguousarray(lab), m, (w, h), flags=cv2.INTER_NEAREST)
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
        return np.ascontiguousarray(img), np.ascontiguousarray(lab)


def wide_colour(img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A uint8 RGB image under a colour cast — white balance ±25 % in red and blue, ±15 % in green (a
    camera's white balance drifts along the amber–blue axis more than towards magenta), saturation
    0.25–1.5, a tenth of the images grey — and a third of them re-compressed as JPEG at quality 20–95 (a
    low-bandwidth link). Why: the network finds the row by its colour, and colour casts, low saturation,
    grey frames and heavy JPEG cost it the most (``croprow robustness --data DATA`` →
    docs/results/perception_v2/flip_below/robustness.md)."""
    out = img.astype(np.float32) * rng.uniform((0.75, 0.85, 0.75), (1.25, 1.15, 1.25))[None, None, :]
    grey = out.mean(axis=2, keepdims=True)
    out = grey + (out - grey) * (0.0 if rng.random() < 0.1 else rng.uniform(0.25, 1.5))
    out = np.clip(out, 0, 255).astype(np.uint8)
    if rng.random() < 0.3:
        out = cv2.imdecode(cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(20, 96))])[1],
                           cv2.IMREAD_UNCHANGED)
    return np.ascontiguousarray(out)
