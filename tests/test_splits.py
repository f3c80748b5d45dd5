"""Splits that cannot leak: views of one scene grouped by content, groups kept whole, the test split's
near-duplicates out of training, and training and selection refusing test images."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from croprow_perception.segmentation import splits
from croprow_perception.segmentation.dataset import list_pairs

pytestmark = [pytest.mark.unit]

ROOT = Path(__file__).resolve().parents[1]


def _scene(seed: int) -> np.ndarray:
    """A 16:9 frame with structure SIFT can find: blotches, bars and noise."""
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.integers(0, 255, (180, 320, 3), dtype=np.uint8), (0, 0), 2)
    img = cv2.resize(img, (910, 512), interpolation=cv2.INTER_CUBIC)
    for _ in range(60):
        c = tuple(int(v) for v in rng.integers(0, 255, 3))
        x, y = int(rng.integers(0, 910)), int(rng.integers(0, 512))
        if rng.random() < 0.5:
            cv2.circle(img, (x, y), int(rng.integers(6, 30)), c, -1)
        else:
            cv2.rectangle(img, (x, y), (x + int(rng.integers(8, 60)), y + int(rng.integers(8, 60))), c, -1)
    return img


def _label(seed: int) -> np.ndarray:
    lab = np.zeros((256, 256), np.uint8)
    x = 110 + seed * 7
    cv2.line(lab, (128, 0), (x, 255), 255, 4)
    return lab


def _write(folder: Path, name: str, img: np.ndarray, lab: np.ndarray) -> None:
    (folder / "image").mkdir(parents=True, exist_ok=True)
    (folder / "label").mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(folder / "image" / f"{name}.jpg"), img)
    cv2.imwrite(str(folder / "label" / f"{name}.jpg"), lab)


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    """Five scenes as CRDLD makes its training views (left and right 512 px crops, the whole frame squeezed),
    in shuffled file order; test/ holds scene 0's frame shifted a little and an unrelated frame."""
    root = tmp_path_factory.mktemp("crdld")
    order = np.random.default_rng(3).permutation(15)
    for k, n in enumerate(order):
        scene, view = divmod(int(n), 3)
        frame = _scene(scene)
        img = {0: frame[:, :512], 1: frame[:, -512:], 2: cv2.resize(frame, (512, 512))}[view]
        _write(root / "train", str(k), img, _label(scene))
    shifted = np.roll(_scene(0), 12, axis=1)
    _write(root / "test", "0", cv2.resize(shifted, (512, 512)), _label(0))
    _write(root / "test", "1", cv2.resize(_scene(99), (512, 512)), _label(1))
    (root / "scene_of.txt").write_text(" ".join(str(int(n) // 3) for n in order))
    (root / "view_of.txt").write_text(" ".join(str(int(n) % 3) for n in order))
    return root


@pytest.fixture(scope="module")
def manifest(root) -> list[splits.Entry]:
    entries = splits.build_manifest(root, val_fraction=0.3, seed=0, progress=False)
    splits.write_manifest(entries, root / "split.csv")
    return entries


def test_views_of_one_scene_share_a_group_and_scenes_do_not(root, manifest):
    scene_of = [int(s) for s in (root / "scene_of.txt").read_text().split()]
    train = {int(Path(e.file).stem): e for e in manifest if e.file.startswith("train/")}
    by_scene: dict[int, set[int]] = {}
    for k, scene in enumerate(scene_of):
        by_scene.setdefault(scene, set()).add(train[k].group)
    assert all(len(groups) == 1 for groups in by_scene.values())  # the squeezed view joins its crops
    assert len({next(iter(g)) for g in by_scene.values()}) == 5  # and no two scenes merge


def test_the_squeezed_whole_frame_is_told_from_its_crops(root, manifest):
    views = [int(s) for s in (root / "view_of.txt").read_text().split()]
    train = {int(Path(e.file).stem): e.view for e in manifest if e.file.startswith("train/")}
    assert [train[k] for k in range(15)] == ["whole" if v == 2 else "crop" for v in views]
    assert all(e.view == "whole" for e in manifest if e.split == "test")


def test_groups_go_to_one_side_and_test_neighbours_are_excluded(root, manifest):
    scene_of = [int(s) for s in (root / "scene_of.txt").read_text().split()]
    side: dict[int, set[str]] = {}
    for e in manifest:
        side.setdefault(e.group, set()).add(e.split)
    assert all(len(s - {"test"}) <= 1 for s in side.values())
    train = {int(Path(e.file).stem): e for e in manifest if e.file.startswith("train/")}
    assert {k for k, e in train.items() if e.split == "excluded"} == {k for k, s in enumerate(scene_of) if s == 0}
    c = splits.counts(manifest)
    assert (c["test"]["images"], c["excluded"]["images"]) == (2, 3)
    assert c["val"]["images"] in (3, 6) and c["train"]["images"] + c["val"]["images"] == 12


def test_manifest_round_trip_and_split_stems(root, manifest):
    assert splits.read_manifest(root / "split.csv") == manifest
    assert splits.manifest_for(root) == root / "split.csv"
    val = splits.split_stems(root / "train", "val")
    train = splits.split_stems(root / "train", "train")
    assert val and train and not val & train
    assert {p.stem for p, _ in list_pairs(root / "train", val)} == val


def test_a_broken_manifest_is_one_clear_error(tmp_path):
    bad = tmp_path / "split.csv"
    bad.write_text("file,sha1,group,split\ntrain/image/0.jpg,abc,0,holdout\n")
    with pytest.raises(splits.ManifestError, match="holdout"):
        splits.read_manifest(bad)


def _croprow(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    folders = [str(ROOT / p) for p in ("croprow_perception", "croprow_control", "croprow_sim", "croprow_msgs_py",
                                        "croprow_bringup")]
    inherited = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(folders + inherited))
    return subprocess.run([sys.executable, "-m", "croprow_bringup.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_training_refuses_a_test_image_wherever_it_is(root, manifest, tmp_path):
    # a copy of a test image under another name in a training folder without a manifest, and the test split
    # given as --val
    data = tmp_path / "data"
    shutil.copytree(root, data)
    (data / "split.csv").unlink()
    shutil.copy(data / "test" / "image" / "1.jpg", data / "train" / "image" / "100.jpg")
    shutil.copy(data / "test" / "label" / "1.jpg", data / "train" / "label" / "100.jpg")
    for extra in ([], ["--val", str(root / "test")]):
        r = _croprow("train", "--data", str(data if not extra else root), *extra, "--epochs", "1",
                     "--out", str(tmp_path / "run"), cwd=tmp_path)
        assert r.returncode == 2, r.stderr
        lines = [ln for ln in r.stderr.splitlines() if ln.startswith("croprow: ")]
        assert len(lines) == 1 and "test split" in lines[0] and "Traceback" not in r.stderr
    assert not (tmp_path / "run" / "best.pt").exists()


@pytest.mark.slow
def test_adapting_refuses_a_test_image_among_its_frames(root, manifest, tmp_path):
    # croprow adapt fine-tunes on the frames it is given: the test split itself, or a folder beside it holding a
    # copy of one of its images under another name
    data = tmp_path / "data"
    shutil.copytree(root, data)
    frames = data / "frames"
    frames.mkdir()
    shutil.copy(root / "train" / "image" / "0.jpg", frames / "a.jpg")
    shutil.copy(root / "test" / "image" / "1.jpg", frames / "b.jpg")
    for source in (root / "test", frames):
        r = _croprow("adapt", str(source), "--out-file", str(tmp_path / "adapted.pt"), cwd=tmp_path)
        lines = [ln for ln in r.stderr.splitlines() if ln.startswith("croprow: ")]
        assert r.returncode == 2 and len(lines) == 1 and "test split" in lines[0], r.stderr
    assert not (tmp_path / "adapted.pt").exists()


@pytest.mark.slow
def test_eval_scores_validation_by_default_and_test_only_when_asked(root, manifest, tmp_path):
    r = _croprow("eval", "--data", str(root), "--out", str(tmp_path / "val"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    images = splits.split_stems(root / "train", "val", views=("whole",))  # the frames as the camera sees them
    assert sum(1 for _ in open(tmp_path / "val" / "per_image.jsonl")) == len(images)
    r = _croprow("eval", "--data", str(root), "--split", "test", "--out", str(tmp_path / "test"), cwd=tmp_path)
    assert r.returncode == 0 and "a report, not a choice" in r.stderr
    assert sum(1 for _ in open(tmp_path / "test" / "per_image.jsonl")) == 2


def test_eval_on_a_root_without_manifest_asks_for_one(tmp_path):
    _write(tmp_path / "bare" / "train", "0", _scene(1)[:, :512], _label(1))
    r = _croprow("eval", "--data", str(tmp_path / "bare"), "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert r.returncode == 2 and "croprow split" in r.stderr and "Traceback" not in r.stderr
