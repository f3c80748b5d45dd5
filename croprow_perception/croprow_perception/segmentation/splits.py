"""Splits that cannot leak: CRDLD-style images grouped into base frames by their content, a validation
part carved out of training by whole groups, and training's near-duplicates of the test split left out.

CRDLD v1's 750 training images are views of 250 base frames (two 512 px crops of the 16:9 frame and the
whole frame squeezed to a square), and neighbouring frames of one drive overlap; a few test frames are views or
neighbours of training frames. Grouping by file numbers would trust the data's order, so images are
linked by what they show: SIFT keypoints matched across all images (each image also stretched to 16:9,
so that a squeezed whole frame meets its own crops) and every candidate pair checked with a RANSAC
similarity transform. Connected images form one group; a group goes to one side whole.

No ROS import. ``croprow split`` writes the manifest (``file,sha1,group,split``); ``croprow train`` reads
it and refuses any image of the test split (by content hash, whatever its path).
"""
from __future__ import annotations

import csv
import hashlib
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from croprow_msgs_py.errors import DataError

from .dataset import IMAGE_SUFFIXES, _numeric_key

SPLITS = ("train", "val", "test", "excluded")
VIEWS = ("whole", "crop")  # the frame squeezed to a square (as the robot's frames reach the network), a 512 px
# crop of the 16:9 frame
MANIFEST_FIELDS = ("file", "sha1", "group", "split", "view")
SHIPPED_DIR = Path(__file__).resolve().parents[1] / "manifests"  # croprow_perception/manifests (package data)
FEATURE_SIDE = 256  # px: images are matched at this height (the keypoints of a 512 px frame, 4x faster)
FEATURES = 300  # SIFT keypoints an image and variant
STRETCH = 16 / 9  # the squeezed whole frames were 16:9 before
NEIGHBOURS = 6  # nearest descriptors looked at for each keypoint
RATIO = 0.8  # Lowe's ratio test against the second-best image
MIN_VOTES = 6  # matched keypoints before a pair is checked geometrically
MIN_INLIERS = 12  # keypoints a similarity transform must explain for two images to show one scene
# a forward camera's central row: in a crop of the frame the row nearest its centre can be a side row,
# slanted by perspective, which the robot never straddles; training validation scores lines on the views
# whose labelled central row is within this of the image vertical
UPRIGHT_DEG = 20.0


class ManifestError(DataError):
    """A split manifest that cannot be read or does not describe the data it is used with."""


class TestSplitError(DataError):
    """Training or selection was about to read an image of the test split."""


@dataclass(frozen=True)
class Entry:
    file: str  # relative to the data root, e.g. train/image/12.jpg
    sha1: str  # of the file's bytes: the test guard recognises an image wherever it is copied
    group: int  # connected images (views of one base frame, or its neighbours)
    split: str  # train, val, test or excluded (training views of a test frame's group)
    view: str = "whole"  # VIEWS


def file_sha1(path: Path) -> str:
    return hashlib.sha1(Path(path).read_bytes()).hexdigest()


def list_images(folder: Path) -> list[Path]:
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder}: not a folder")
    return sorted((p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES), key=_numeric_key)


def _features(path: Path, sift) -> list[tuple[np.ndarray, np.ndarray]]:
    """(points, descriptors) of the image as it is and stretched to 16:9, at FEATURE_SIDE px high."""
    grey = cv2.imdecode(np.fromfile(str(path), dtype=np.uint8), cv2.IMREAD_GRAYSCALE)
    if grey is None:
        raise DataError(f"{path}: not a decodable image")
    out = []
    for width in (FEATURE_SIDE, int(round(FEATURE_SIDE * STRETCH))):
        g = cv2.resize(grey, (width, FEATURE_SIDE), interpolation=cv2.INTER_AREA)
        kps, desc = sift.detectAndCompute(g, None)
        if desc is None:
            desc = np.zeros((0, 128), np.float32)
        out.append((np.float32([k.pt for k in kps]).reshape(-1, 2), desc))
    return out


def match_images(paths: list[Path], progress: bool = True) -> np.ndarray:
    """Symmetric (n, n) matrix of RANSAC inliers between every two images (0: not a candidate)."""
    from tqdm import tqdm

    sift = cv2.SIFT_create(nfeatures=FEATURES)
    feats = [_features(p, sift) for p in tqdm(paths, desc="keypoints", unit="img", disable=not progress)]
    sets = [(i, v) for i in range(len(paths)) for v in range(2)]
    pts = [feats[i][v][0] for i, v in sets]
    desc = [feats[i][v][1] for i, v in sets]
    owner = np.concatenate([np.full(len(d), s) for s, d in enumerate(desc)]).astype(np.int64)
    image_of = np.array([i for i, _ in sets])
    local = np.concatenate([np.arange(len(d)) for d in desc])
    all_desc = np.vstack(desc).astype(np.float32)
    matcher = cv2.FlannBasedMatcher(dict(algorithm=1, trees=4), dict(checks=32))
    matcher.add([all_desc])
    matcher.train()
    pairs: dict[tuple[int, int], list[tuple[int, int]]] = {}
    step = 20000
    for start in tqdm(range(0, len(all_desc), step), desc="matching", unit="chunk", disable=not progress):
        for q, ms in enumerate(matcher.knnMatch(all_desc[start:start + step], k=NEIGHBOURS), start):
            a = image_of[owner[q]]
            others = [m for m in ms if image_of[owner[m.trainIdx]] != a]
            if not others:
                continue
            best = others[0]
            b_img = image_of[owner[best.trainIdx]]
            second = next((m for m in others[1:] if image_of[owner[m.trainIdx]] != b_img), None)
            if second is not None and best.distance >= RATIO * second.distance:
                continue
            pairs.setdefault((owner[q], owner[best.trainIdx]), []).append((q, best.trainIdx))
    n = len(paths)
    inliers = np.zeros((n, n), np.int32)
    for (sa, sb), ms in pairs.items():
        if len(ms) < MIN_VOTES:
            continue
        src = np.float32([pts[sa][local[q]] for q, _ in ms])
        dst = np.float32([pts[sb][local[t]] for _, t in ms])
        _, mask = cv2.estimateAffinePartial2D(src, dst, method=cv2.RANSAC, ransacReprojThreshold=4.0)
        if mask is None:
            continue
        a, b = image_of[sa], image_of[sb]
        count = int(mask.sum())
        inliers[a, b] = inliers[b, a] = max(inliers[a, b], count)
    return inliers


def _pair_geometry(fa, fb, matcher) -> tuple[int, int, int, float]:
    """(inliers, variant of a, variant of b, rotation in degrees) of the best-matching variants of two
    images' ``_features``."""
    best = (0, 0, 0, 0.0)
    for va in range(2):
        for vb in range(2):
            (pa, da), (pb, db) = fa[va], fb[vb]
            if len(da) < 2 or len(db) < 2:
                continue
            ms = [m[0] for m in matcher.knnMatch(da, db, k=2) if len(m) == 2 and m[0].distance < RATIO * m[1].distance]
            if len(ms) < MIN_VOTES:
                continue
            src = np.float32([pa[m.queryIdx] for m in ms])
            dst = np.float32([pb[m.trainIdx] for m in ms])
            t, mask = cv2.estimateAffinePartial2D(src, dst, method=cv2.RANSAC, ransacReprojThreshold=4.0)
            if mask is not None and int(mask.sum()) > best[0]:
                best = (int(mask.sum()), va, vb, float(np.degrees(np.arctan2(t[1, 0], t[0, 0]))))
    return best


def view_kinds(paths: list[Path], groups: np.ndarray, is_test: np.ndarray, progress: bool = True) -> list[str]:
    """Which view each image is (VIEWS), from how it matches the other images of its group: a squeezed whole
    frame meets its crops once stretched back to 16:9. In a group where one is found so, the others are its
    crops. In a group without one, images at a camera's own aspect (a user's frames, neighbours of one drive)
    are whole frames; square ones (CRDLD's views) cannot be told apart, and a crop scored as the robot's view
    would measure a side row, so they count as crops. Test images are whole frames."""
    from tqdm import tqdm

    sift = cv2.SIFT_create(nfeatures=FEATURES)
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    kinds = ["whole"] * len(paths)
    members: dict[int, list[int]] = {}
    for i, g in enumerate(groups.tolist()):
        if not is_test[i]:
            members.setdefault(g, []).append(i)
    for idx in tqdm(list(members.values()), desc="views", unit="group", disable=not progress):
        if len(idx) < 2:
            continue
        feats = {i: _features(paths[i], sift) for i in idx}
        wholes = set()
        for i in idx:
            inl, vi, vj, _ = max((_pair_geometry(feats[i], feats[j], matcher) for j in idx if j != i),
                                 key=lambda b: b[0])
            if inl >= MIN_INLIERS and (vi, vj) == (1, 0):
                wholes.add(i)
        if wholes:
            for i in idx:
                kinds[i] = "whole" if i in wholes else "crop"
        else:
            for i in idx:
                h, w = cv2.imread(str(paths[i]), cv2.IMREAD_REDUCED_GRAYSCALE_8).shape[:2]
                if abs(w - h) <= 1:
                    kinds[i] = "crop"
    return kinds


def components(linked: np.ndarray) -> np.ndarray:
    """Group label of each node of a boolean adjacency matrix (connected components)."""
    n = len(linked)
    label = np.full(n, -1, np.int64)
    group = 0
    for seed in range(n):
        if label[seed] >= 0:
            continue
        stack, label[seed] = [seed], group
        while stack:
            u = stack.pop()
            for v in np.flatnonzero(linked[u]):
                if label[v] < 0:
                    label[v] = group
                    stack.append(v)
        group += 1
    return label


def assign(groups: np.ndarray, is_test: np.ndarray, val_fraction: float, seed: int) -> list[str]:
    """Each image's split: test as given; the training images of a group that holds a test image
    ``excluded``; whole groups of the rest to ``val`` until ``val_fraction`` of those images."""
    if not 0.0 < val_fraction < 1.0:
        raise ValueError(f"val_fraction must be within (0, 1), got {val_fraction}")
    touched = set(groups[is_test].tolist())
    free = sorted(set(groups[~is_test].tolist()) - touched)
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(free))
    total = int(np.sum([np.sum((groups == g) & ~is_test) for g in free]))
    val, count = set(), 0
    for k in order:
        if count >= val_fraction * total:
            break
        val.add(free[k])
        count += int(np.sum((groups == free[k]) & ~is_test))
    out = []
    for g, t in zip(groups.tolist(), is_test.tolist()):
        out.append("test" if t else "excluded" if g in touched else "val" if g in val else "train")
    return out


def build_manifest(root: Path, val_fraction: float = 0.2, seed: int = 0, progress: bool = True,
                   min_inliers: int = MIN_INLIERS) -> list[Entry]:
    """The manifest of a CRDLD-style root holding ``train/image`` and ``test/image``."""
    root = Path(root)
    train = list_images(root / "train" / "image")
    test = list_images(root / "test" / "image") if (root / "test" / "image").is_dir() else []
    paths = train + test
    inliers = match_images(paths, progress)
    groups = components(inliers >= min_inliers)
    is_test = np.array([False] * len(train) + [True] * len(test))
    splits = assign(groups, is_test, val_fraction, seed)
    views = view_kinds(paths, groups, is_test, progress)
    return [Entry(p.relative_to(root).as_posix(), file_sha1(p), int(g), s, v)
            for p, g, s, v in zip(paths, groups, splits, views)]


def write_manifest(entries: Iterable[Entry], path: Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(MANIFEST_FIELDS)
        for e in entries:
            w.writerow((e.file, e.sha1, e.group, e.split, e.view))


def read_manifest(path: Path) -> list[Entry]:
    path = Path(path)
    try:
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        raise ManifestError(f"{path}: {exc.strerror or exc}") from None
    out = []
    for n, r in enumerate(rows, 2):
        try:
            e = Entry(r["file"], r["sha1"], int(r["group"]), r["split"], r.get("view") or "whole")
        except (KeyError, TypeError, ValueError):
            raise ManifestError(f"{path}:{n}: not a split manifest row (columns {','.join(MANIFEST_FIELDS)})") from None
        if e.split not in SPLITS or e.view not in VIEWS:
            raise ManifestError(f"{path}:{n}: split {e.split!r} / view {e.view!r} is not one of {', '.join(SPLITS)} "
                                f"/ {', '.join(VIEWS)}")
        out.append(e)
    if not out:
        raise ManifestError(f"{path}: no rows")
    return out


def counts(entries: Iterable[Entry]) -> dict:
    """Images and groups of each split."""
    entries = list(entries)
    out = {}
    for s in SPLITS:
        part = [e for e in entries if e.split == s]
        out[s] = {"images": len(part), "groups": len({e.group for e in part})}
    return out


def shipped_manifests() -> list[Path]:
    return sorted(SHIPPED_DIR.glob("*.csv"))


def test_hashes(manifests: Iterable[Path] | None = None) -> set[str]:
    """Content hashes of every test image the known manifests name (the shipped ones by default)."""
    out: set[str] = set()
    for m in shipped_manifests() if manifests is None else manifests:
        out.update(e.sha1 for e in read_manifest(m) if e.split == "test")
    return out


def manifest_for(root: Path) -> Path | None:
    """The manifest for a data root: ROOT/split.csv, else the shipped manifest whose files are there
    with the same content (checked on a sample of its images), else None."""
    root = Path(root)
    own = root / "split.csv"
    if own.is_file():
        return own
    for m in shipped_manifests():
        entries = read_manifest(m)
        sample = entries[:: max(1, len(entries) // 20)]
        if all((root / e.file).is_file() and file_sha1(root / e.file) == e.sha1 for e in sample):
            return m
    return None


def split_stems(folder: Path, split: str, views: tuple[str, ...] = VIEWS) -> set[str] | None:
    """The stems of ``folder``'s images (``folder`` = ROOT/train or ROOT/test) that ROOT's manifest puts in
    ``split`` (of these ``views``); None when ROOT has no manifest."""
    folder = Path(folder)
    manifest = manifest_for(folder.parent)
    if manifest is None:
        return None
    prefix = folder.name + "/"
    stems = {Path(e.file).stem for e in read_manifest(manifest)
             if e.split == split and e.view in views and e.file.startswith(prefix)}
    if not stems:
        raise ManifestError(f"{manifest}: no {split} images in {folder}")
    return stems


def known_test_hashes(*roots: Path) -> set[str]:
    """Test images' hashes: of the shipped manifests, of the manifests of ``roots`` (data folders) and of
    the images in each root's ``test/image``."""
    own = [m for r in roots if (m := manifest_for(Path(r))) is not None]
    out = test_hashes(shipped_manifests() + own)
    for r in roots:
        if (Path(r) / "test" / "image").is_dir():
            out.update(file_sha1(p) for p in list_images(Path(r) / "test" / "image"))
    return out


def select(root: Path, manifest: Path, split: str) -> list[Path]:
    """The image paths of one split of ``root`` by ``manifest``; ManifestError when a file is missing or
    has changed."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
    root = Path(root)
    out = []
    for e in read_manifest(manifest):
        if e.split != split:
            continue
        p = root / e.file
        if not p.is_file():
            raise ManifestError(f"{manifest}: {e.file} is not in {root}")
        out.append(p)
    if not out:
        raise ManifestError(f"{manifest}: no {split} images")
    return out


def refuse_test_images(paths: Iterable[Path], hashes: set[str], what: str) -> None:
    """TestSplitError when any of ``paths`` is an image of the test split (by content)."""
    if not hashes:
        return
    for p in paths:
        if file_sha1(p) in hashes:
            raise TestSplitError(f"{what}: {p} is an image of the test split; training and every choice are made "
                                 "on training and validation images (the split manifest); the test split is read "
                                 "only by 'croprow eval --split test' for the final report")
