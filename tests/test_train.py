"""``croprow train`` as a user runs it (a tiny network, one epoch on the fixture frames) and its label thinning."""
import json
import subprocess
import sys

import numpy as np
import pytest

from croprow_perception.dataset import read_label, thin_label
from croprow_perception.groundtruth import central_row_from_label

CROPROW = [sys.executable, "-m", "croprow_msgs_py.cli"]


def test_thin_label_shortens_each_run_about_its_centre_and_never_removes_one():
    lab = np.zeros((3, 12), np.uint8)
    lab[0, 2:8] = 1  # 6 px → 2 px in the middle
    lab[1, 0:2] = lab[1, 5] = 1  # 2 px at the edge, a single pixel
    lab[2, 9:12] = 1  # 3 px to the right edge
    want = np.zeros_like(lab)
    want[0, 4:6] = want[1, 0] = want[1, 5] = want[2, 10] = 1
    assert np.array_equal(thin_label(lab, 2), want)
    assert thin_label(lab, 0) is lab


def test_thin_labels_keep_the_central_row(fixtures):
    for path in sorted((fixtures / "field" / "label").glob("*.png")):
        lab = read_label(path, (192, 192))
        thin = thin_label(lab, 1)
        assert 0.3 < thin.sum() / lab.sum() < 0.8
        a, b = central_row_from_label(lab), central_row_from_label(thin)
        assert (b.lx1, b.lx2) == pytest.approx((a.lx1, a.lx2), abs=2.0)


def test_train_one_epoch_exports_a_model_that_detect_loads(fixtures, tmp_path):
    field = fixtures / "field"
    res = subprocess.run(CROPROW + ["train", "--data", str(field), "--val", str(field), "--epochs", "1",
                                    "--input-size", "64", "--base-channels", "4", "--depth", "2", "--batch-size", "5",
                                    "--label-thin", "1", "--threads", "1", "--out", str(tmp_path / "run"),
                                    "--export", str(tmp_path / "m.pt")], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    best = json.loads(res.stdout.strip().splitlines()[-1])
    assert set(best) == {"iou", "dtheta_mean_deg", "dlx2_mean_px", "detection_rate"}
    det = subprocess.run(CROPROW + ["detect", str(field / "image"), "--model", str(tmp_path / "m.pt"),
                                    "--out", str(tmp_path / "r.jsonl")], capture_output=True, text=True, timeout=300)
    assert det.returncode == 0, det.stderr
    assert len((tmp_path / "r.jsonl").read_text().splitlines()) == 5
    from croprow_perception.model_io import load_checkpoint

    model, extra = load_checkpoint(tmp_path / "m.pt")
    assert model.config.input_size == 64 and extra["train_config"]["label_thin"] == 1
