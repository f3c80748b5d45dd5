"""``croprow train`` as a user runs it (a tiny network, one epoch on the fixture frames), its label thinning,
the strided-stem network it can train and the inference form of a trained one."""
import copy
import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from croprow_perception.evaluation.groundtruth import central_row_from_label
from croprow_perception.ground.ground import GroundCamera
from croprow_perception.segmentation.dataset import (
    Augmenter,
    CameraPerturbation,
    Sample,
    camera_homography,
    draw_perturbation,
    erase_rows,
    read_label,
    read_rgb,
    thin_label,
    warp_ground,
)
from croprow_perception.segmentation.unet import (
    InferenceUNet,
    UNet,
    UNetConfig,
    fuse_batchnorm,
    strided_from_full,
)

pytestmark = [pytest.mark.unit]

CROPROW = [sys.executable, "-m", "croprow_bringup.cli"]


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



def _fixture_pairs(fixtures, size=192):
    from croprow_perception.segmentation.dataset import list_pairs

    for img_path, lab_path in list_pairs(fixtures / "field"):
        img, lab = read_rgb(img_path), read_label(lab_path, (size, size))
        yield cv2.resize(img, (size, size), interpolation=cv2.INTER_AREA), lab


def test_erased_rows_are_painted_with_the_soil_beside_them_and_the_label_kept(fixtures):
    """Each painted stretch lies in the lower 65 %, covers row pixels, and is a copy of the same image
    rows shifted sideways onto ground the label has no row in."""
    for k, (img, lab) in enumerate(_fixture_pairs(fixtures)):
        before = lab.copy()
        out = erase_rows(img, lab, np.random.default_rng(k), patches=1)
        assert np.array_equal(lab, before) and out.shape == img.shape and out.dtype == np.uint8
        ys, xs = np.nonzero((out != img).any(axis=2))
        assert ys.size and ys.min() >= int(0.35 * lab.shape[0])
        y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
        assert lab[y0:y1, x0:x1].any()
        patch = out[y0:y1, x0:x1]
        sources = [a for a in range(lab.shape[1] - (x1 - x0) + 1)
                   if np.array_equal(img[y0:y1, a:a + x1 - x0], patch) and not lab[y0:y1, a:a + x1 - x0].any()]
        assert sources, "the paint is not the row-free ground of the same rows"
        assert np.array_equal(erase_rows(img, lab, np.random.default_rng(k), patches=1), out)
    assert np.array_equal(erase_rows(img, np.zeros_like(lab), np.random.default_rng(0)), img)


def test_without_row_erasure_the_augmentation_draws_what_it_drew_before(fixtures):
    """``row_erase`` 0 takes nothing from the random stream: the shipped models' training runs replay."""
    img, lab = next(_fixture_pairs(fixtures))
    aug = Augmenter(np.random.default_rng(5))
    state = aug.rng.bit_generator.state
    assert aug.student(img, lab) is img and aug.rng.bit_generator.state == state


def test_wide_colour_augmentation_reaches_grey_and_strong_casts_that_mild_never_draws(fixtures):
    """The student's view only: the teachers' stays the mildly augmented image."""
    img, lab = next(_fixture_pairs(fixtures))

    def chroma(x):  # mean distance from each pixel's grey, relative to the frame's own
        x = x.astype(np.float32)
        return float(np.abs(x - x.mean(axis=2, keepdims=True)).mean())

    base = chroma(img)
    for colour, grey_share in (("mild", (0.0, 0.0)), ("wide", (0.04, 0.25))):
        aug = Augmenter(np.random.default_rng(7), colour=colour)
        ratios = np.array([chroma(aug.student(*aug(img, lab))) / base for _ in range(200)])
        assert grey_share[0] <= np.mean(ratios < 0.3) <= grey_share[1], colour
    with pytest.raises(ValueError, match="mild or wide"):
        Augmenter(np.random.default_rng(0), colour="loud")


def test_the_default_geometry_draws_what_the_shipped_models_were_trained_with(fixtures):
    """Six augmentations of a fixture frame at 256x112 hash as they did before ``geometry`` existed, and
    leave the random stream where they left it: the shipped recipe replays."""
    import hashlib

    from croprow_perception.segmentation.dataset import list_pairs

    img_p, lab_p = list_pairs(fixtures / "field")[0]
    img = cv2.resize(read_rgb(img_p), (256, 112), interpolation=cv2.INTER_AREA)
    lab = read_label(lab_p, (256, 112))
    for aug in (Augmenter(np.random.default_rng(11)), Augmenter(np.random.default_rng(11), geometry="mild")):
        digest = hashlib.sha256()
        for _ in range(6):
            a, b = aug(img, lab)
            digest.update(a.tobytes())
            digest.update(b.tobytes())
        assert digest.hexdigest()[:16] == "0328b6b50ee4844c"
        assert aug.rng.bit_generator.state["state"]["state"] == 139716252219467246516166692992196580328
    camera = Augmenter(np.random.default_rng(11), geometry="camera")
    assert any(not np.array_equal(camera(img, lab)[1], Augmenter(np.random.default_rng(11))(img, lab)[1])
               for _ in range(3))
    with pytest.raises(ValueError, match="mild or camera"):
        Augmenter(np.random.default_rng(0), geometry="tilted")


def test_the_unperturbed_camera_warps_nothing(fixtures):
    img, lab = next(_fixture_pairs(fixtures))
    h = camera_homography(lab.shape[1], lab.shape[0], CameraPerturbation())
    assert np.allclose(h, np.eye(3), atol=1e-6)
    out_img, out_lab = warp_ground(img, lab, h)
    assert np.abs(out_img.astype(int) - img).max() <= 1 and np.array_equal(out_lab, lab)


def test_looking_up_brings_the_horizon_down_into_the_frame():
    """Pitched up, the ground moves down the frame and the rows above the new horizon (where the moved
    camera's rays miss the ground, ``ground.GroundCamera.row_ground``) get no ground and no row; pitched down
    it moves up."""
    w, hgt = 256, 112
    centre = np.array([(w - 1) / 2, (hgt - 1) / 2, 1.0])
    moves = {}
    for pitch in (-10.0, 10.0):
        h = camera_homography(w, hgt, CameraPerturbation(pitch_deg=pitch))
        p = h @ centre
        moves[pitch] = p[1] / p[2] - centre[1]
    assert moves[10.0] > 15 and moves[-10.0] < -15
    h = camera_homography(w, hgt, CameraPerturbation(pitch_deg=10.0))
    nominal = GroundCamera.from_fov(w, hgt)
    up = GroundCamera.from_fov(w, hgt, type(nominal.mount)(pitch_deg=-15.0))
    sky = np.isnan(up.row_ground(np.arange(hgt))[0])
    assert 5 < sky.sum() < hgt / 2 and sky[0] and not sky[-1]  # the horizon is in the frame, near the top
    lab = np.ones((hgt, w), np.uint8)
    out_lab = warp_ground(np.zeros((hgt, w, 3), np.uint8), lab, h)[1]
    assert not out_lab[sky].any() and out_lab[~sky].mean() > 0.5


def test_a_warped_row_label_stays_a_thin_straight_line():
    """A homography maps lines to lines: a 5 px straight row stays straight (its pixels within a few px of
    the warped centre line) and no wider than a pixel more, however the camera was perturbed."""
    w, hgt = 256, 112
    lab = np.zeros((hgt, w), np.uint8)
    v = np.arange(hgt)
    centre = 128 + (v - hgt) * 0.4  # a row leaning left towards the top
    for r, c in zip(v, centre):
        lab[r, int(round(c)) - 2:int(round(c)) + 3] = 1
    rng = np.random.default_rng(4)
    for _ in range(20):
        p = draw_perturbation(rng)
        h = camera_homography(w, hgt, p)
        out = warp_ground(np.zeros((hgt, w, 3), np.uint8), lab, h)[1]
        ys, xs = np.nonzero(out)
        assert ys.size > 40, p
        # the true warped centre line, through two of its points
        a, b = h @ [centre[-1], hgt - 1, 1], h @ [centre[hgt // 2], hgt // 2, 1]
        a, b = a[:2] / a[2], b[:2] / b[2]
        normal = np.array([b[1] - a[1], a[0] - b[0]]) / np.hypot(*(b - a))
        dist = np.abs((np.stack([xs, ys], 1) - a) @ normal)
        assert dist.max() < 4.5, p
        padded = np.pad(out, ((0, 0), (1, 1))).astype(np.int8)
        step = np.diff(padded, axis=1)
        widths = np.nonzero(step == -1)[1] - np.nonzero(step == 1)[1]
        assert np.median(widths) <= 6, p


def test_the_teachers_see_each_training_image_before_its_rows_are_painted(fixtures):
    from croprow_perception.segmentation.train import make_batch

    samples = [Sample(str(i), img, lab) for i, (img, lab) in enumerate(_fixture_pairs(fixtures))]
    one = np.array([0])  # (the painting draws from the stream: a second image would be augmented otherwise)
    plain = make_batch(samples, one, Augmenter(np.random.default_rng(2)))
    for student_only in ({"row_erase": 1.0}, {"colour": "wide"}):
        x, y, seen = make_batch(samples, one, Augmenter(np.random.default_rng(2), **student_only))
        assert torch.equal(seen, plain[0]) and torch.equal(y, plain[1]) and not torch.equal(x, seen)
    assert plain[2] is plain[0]


def _train_tiny(field, out, *flags, epochs: int = 1) -> subprocess.CompletedProcess:
    """`croprow train` of a tiny network (64 px, 4 channels, depth 2) on the fixture frames, validated on them."""
    return subprocess.run(CROPROW + ["train", "--data", str(field), "--val", str(field), "--epochs", str(epochs),
                                     "--input-size", "64", "--base-channels", "4", "--depth", "2", "--batch-size", "5",
                                     "--threads", "1", "--out", str(out), *map(str, flags)],
                          capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_train_one_epoch_exports_a_model_that_detect_loads(fixtures, tmp_path):
    field = fixtures / "field"
    res = _train_tiny(field, tmp_path / "run", "--label-thin", 1, "--export", tmp_path / "m.pt")
    assert res.returncode == 0, res.stderr
    best = json.loads(res.stdout.strip().splitlines()[-1])
    assert set(best) == {"iou", "dtheta_mean_deg", "dlx2_mean_px", "detection_rate"}
    det = subprocess.run(CROPROW + ["detect", str(field / "image"), "--model", str(tmp_path / "m.pt"),
                                    "--out-file", str(tmp_path / "r.jsonl")],
                         capture_output=True, text=True, timeout=300)
    assert det.returncode == 0, det.stderr
    assert len((tmp_path / "r.jsonl").read_text().splitlines()) == 5
    from croprow_perception.segmentation.model_io import load_checkpoint

    model, extra = load_checkpoint(tmp_path / "m.pt")
    assert model.config.input_size == 64 and extra["train_config"]["label_thin"] == 1


@pytest.mark.slow
def test_keep_final_exports_the_last_epoch_not_the_one_chosen_on_validation(fixtures, tmp_path):
    field = fixtures / "field"
    res = _train_tiny(field, tmp_path / "run", "--keep", "final", "--export", tmp_path / "m.pt", epochs=2)
    assert res.returncode == 0, res.stderr
    assert "final checkpoint copied" in res.stderr
    from croprow_perception.segmentation.model_io import load_checkpoint

    assert load_checkpoint(tmp_path / "m.pt")[1]["epoch"] == 2
    assert load_checkpoint(tmp_path / "run" / "final.pt")[1]["epoch"] == 2


def _trained_looking(config: UNetConfig, seed: int) -> UNet:
    """A network with non-trivial BatchNorm statistics (fresh ones are the identity)."""
    torch.manual_seed(seed)
    model = UNet(config)
    for m in model.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.5, 0.5), m.running_var.uniform_(0.5, 2.0), m.weight.data.uniform_(0.5, 1.5)
    return model.eval()


def test_strided_stem_gives_full_size_logits_and_folds_its_batchnorm_exactly():
    model = _trained_looking(UNetConfig(3, 4, 3, 48, stem_stride=2), 0)
    assert model.inc[0].stride == (2, 2) and len(model.downs) == 2 and model.head.in_channels == 8
    x = torch.randn(2, 3, 48, 48)
    with torch.no_grad():
        want = model(x)
        got = fuse_batchnorm(model)(x)
    assert want.shape == (2, 1, 48, 48)
    assert torch.allclose(got, want, atol=1e-5)  # the folded stem keeps its stride


@pytest.mark.parametrize("config", [UNetConfig(3, 4, 3, 64), UNetConfig(3, 4, 3, 64, input_height=48),
                                    UNetConfig(3, 4, 3, 48, stem_stride=2), UNetConfig(3, 8, 4, 96)],
                         ids=["square", "non-square", "strided", "default-widths"])
def test_the_inference_network_computes_the_trained_networks_function(config):
    model = _trained_looking(config, 2)
    fast = InferenceUNet(model)
    h, w = config.input_shape
    x = torch.randn(2, 3, h, w).to(memory_format=torch.channels_last)
    with torch.inference_mode():
        want, got = model(x), fast(x)
    assert got.shape == want.shape == (2, 1, h, w)
    torch.testing.assert_close(got, want, rtol=0, atol=2e-5)
    assert not any(isinstance(m, nn.BatchNorm2d) for m in fast.modules())
    assert any(isinstance(m, nn.BatchNorm2d) for m in model.modules())  # the trained network is left as it was


@pytest.mark.parametrize("new_parameters", [False, True], ids=["data-swapped", "parameters-replaced"])
def test_the_inference_network_follows_a_conversion_of_its_parameters(new_parameters):
    """Its layers run as plain calls on the parameters themselves: after .double() they must be the
    converted ones, also where the conversion makes new Parameter objects (torch's future default)."""
    config = UNetConfig(3, 4, 2, 32)
    fast = InferenceUNet(_trained_looking(config, 2))
    x = torch.randn(1, 3, 32, 32)
    was = torch.__future__.get_overwrite_module_params_on_conversion()
    try:
        torch.__future__.set_overwrite_module_params_on_conversion(new_parameters)
        with torch.inference_mode():
            before = fast(x.to(memory_format=torch.channels_last))
            fast.double()
            after = fast(x.double().to(memory_format=torch.channels_last))
    finally:
        torch.__future__.set_overwrite_module_params_on_conversion(was)
    assert after.dtype == torch.float64
    torch.testing.assert_close(after.float(), before, rtol=0, atol=1e-5)


def test_the_folded_and_inference_networks_stay_on_the_trained_networks_device():
    """No GPU here: the meta device stands for one (a layer made on the CPU would show)."""
    model = UNet(UNetConfig(3, 4, 2, 32)).to("meta").eval()
    assert {p.device.type for p in InferenceUNet(model).parameters()} == {"meta"}
    assert {p.device.type for p in fuse_batchnorm(model).parameters()} == {"meta"}


def test_loading_a_model_and_detecting_a_frame_imports_no_dynamo():
    """torch._dynamo imports triton, which crashes the process of some CUDA builds of torch: loading the
    shipped model, detecting frames and folding a network on another device (meta) must not import it."""
    code = ("import json, sys, numpy as np, torch\n"
            "from croprow_perception.detector import CropRowDetector, DetectorConfig\n"
            "from croprow_perception.segmentation.unet import InferenceUNet, UNet, UNetConfig, fuse_batchnorm\n"
            "det = CropRowDetector(DetectorConfig(threads=1))\n"
            "frame = np.random.default_rng(0).integers(0, 256, (360, 640, 3), dtype=np.uint8)\n"
            "[det.detect(frame) for _ in range(2)]\n"
            "InferenceUNet(UNet(UNetConfig(3, 4, 2, 32)).to('meta').eval())\n"
            "fuse_batchnorm(UNet(UNetConfig(3, 4, 2, 32)).to('meta').eval())\n"
            "print(json.dumps({m: m in sys.modules for m in ('torch._dynamo', 'triton')}))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout.splitlines()[-1]) == {"torch._dynamo": False, "triton": False}


def test_strided_maxima_pool_as_max_pool2d_does_odd_sides_included():
    from croprow_perception.segmentation.unet import max_pool2

    for h, w in ((160, 224), (11, 13), (2, 3)):
        x = torch.randn(1, 8, h, w).to(memory_format=torch.channels_last)
        assert torch.equal(max_pool2(x), F.max_pool2d(x, 2))


def test_strided_stem_starts_from_a_full_resolution_models_lower_levels():
    full = _trained_looking(UNetConfig(3, 4, 3, 48), 1)
    strided = UNet(UNetConfig(3, 4, 3, 48, stem_stride=2))
    fresh = strided_from_full(full, strided)
    assert fresh == ["head.bias", "head.weight", "inc.0.weight", "inc.1.bias", "inc.1.num_batches_tracked",
                     "inc.1.running_mean", "inc.1.running_var", "inc.1.weight"]
    a, b = full.state_dict(), strided.state_dict()
    assert torch.equal(b["downs.0.0.weight"], a["downs.1.0.weight"])
    assert torch.equal(b["inc.3.weight"], a["downs.0.3.weight"])
    assert torch.equal(b["ups.1.3.weight"], a["ups.1.3.weight"])
    with pytest.raises(ValueError, match="cannot map"):
        strided_from_full(full, UNet(UNetConfig(3, 4, 2, 48, stem_stride=2)))
    with pytest.raises(ValueError, match="stem_stride must be 1 or 2"):
        UNetConfig(stem_stride=4)


@pytest.mark.slow
def test_train_a_strided_stem_from_a_full_resolution_checkpoint(fixtures, tmp_path):
    from croprow_perception.segmentation.model_io import load_checkpoint, save_checkpoint

    save_checkpoint(tmp_path / "full.pt", _trained_looking(UNetConfig(3, 4, 2, 64), 2))
    field = fixtures / "field"
    res = _train_tiny(field, tmp_path / "run", "--stem-stride", 2, "--init", tmp_path / "full.pt")
    assert res.returncode == 0, res.stderr
    assert "full-resolution weights carried over; new: head.bias" in res.stdout
    model, _ = load_checkpoint(tmp_path / "run" / "best.pt")
    assert model.config.stem_stride == 2
    bad = subprocess.run(CROPROW + ["train", "--data", str(field), "--epochs", "1", "--input-size", "64",
                                    "--base-channels", "4", "--depth", "3", "--stem-stride", "2",
                                    "--init", str(tmp_path / "full.pt"), "--out", str(tmp_path / "bad")],
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "has architecture" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.slow
def test_a_non_square_input_is_trained_and_detected_in_the_camera_frames_pixels(fixtures, tmp_path):
    from croprow_perception.detector import CropRowDetector, DetectorConfig
    from croprow_perception.segmentation.model_io import load_checkpoint, save_checkpoint

    save_checkpoint(tmp_path / "square.pt", _trained_looking(UNetConfig(3, 4, 2, 64), 8))
    res = _train_tiny(fixtures / "field", tmp_path / "run", "--input-size", 96, "--input-height", 64,
                      "--init", tmp_path / "square.pt")  # a square model's weights serve any input shape
    assert res.returncode == 0, res.stderr
    model, extra = load_checkpoint(tmp_path / "run" / "best.pt")
    assert model.config.input_shape == (64, 96) and extra["train_config"]["input_height"] == 64
    det = CropRowDetector(DetectorConfig(model_path=tmp_path / "run" / "best.pt", threads=1))
    assert det.size == (96, 64)
    frame = np.random.default_rng(0).integers(0, 256, (360, 640, 3), dtype=np.uint8)
    x = det.prepare(frame)
    assert tuple(x.shape) == (1, 3, 64, 96)
    assert det.segment(frame).shape == (64, 96)
    d = det.detect(frame)
    assert (d.width, d.height) == (640, 360) and (d.line is None or (d.line.width, d.line.height) == (640, 360))
    bad = _train_tiny(fixtures / "field", tmp_path / "bad", "--input-height", -1)
    assert bad.returncode == 2 and "--input-height must be >= 0" in bad.stderr


def test_distillation_targets_blend_the_labels_with_the_teachers_mean_probability():
    import torch.nn.functional as F

    from croprow_perception.segmentation.train import distilled_targets

    t64 = fuse_batchnorm(_trained_looking(UNetConfig(3, 4, 2, 64), 3)).eval()
    t96 = fuse_batchnorm(_trained_looking(UNetConfig(3, 4, 2, 96), 5)).eval()
    x = torch.rand(2, 3, 64, 64)
    y = (torch.rand(2, 1, 64, 64) > 0.9).float()
    assert distilled_targets([], x, y, 0.5) is y
    with torch.no_grad():
        p64 = torch.sigmoid(t64(x))
        up = F.interpolate(x, size=(96, 96), mode="bilinear", align_corners=False)
        p96 = F.interpolate(torch.sigmoid(t96(up)), size=(64, 64), mode="bilinear", align_corners=False)
    t = distilled_targets([t64], x, y, 0.25)
    assert not t.requires_grad
    assert torch.allclose(t, 0.75 * y + 0.25 * p64)
    assert torch.equal(distilled_targets([t64], x, y, 1.0), p64)
    assert torch.allclose(distilled_targets([t64, t96], x, y, 0.5), 0.5 * y + 0.25 * (p64 + p96), atol=1e-6)


def test_a_flipped_teacher_is_the_mean_with_its_mirror_image():
    """``--teacher-flip``: the teacher's map of the mirrored batch, mirrored back, joins the mean — the
    same as a second teacher whose every kernel is mirrored (a network computes flip(f(flip(x))) that way)."""
    from croprow_perception.segmentation.train import distilled_targets

    t = fuse_batchnorm(_trained_looking(UNetConfig(3, 4, 2, 64), 3)).eval()
    mirror = copy.deepcopy(t)
    with torch.no_grad():
        for conv in (m for m in mirror.modules() if isinstance(m, torch.nn.Conv2d)):
            conv.weight.copy_(conv.weight.flip(-1))
    x = torch.rand(2, 3, 64, 64)
    y = (torch.rand(2, 1, 64, 64) > 0.9).float()
    with torch.no_grad():
        p, pm = torch.sigmoid(t(x)), torch.sigmoid(mirror(x))
    assert not torch.allclose(p, pm, atol=1e-3)  # the teacher is not symmetric: the flip changes the target
    assert torch.allclose(distilled_targets([t], x, y, 0.5, flip=True), 0.5 * y + 0.25 * (p + pm), atol=1e-6)
    assert torch.allclose(distilled_targets([t], x, y, 0.5, flip=True), distilled_targets([t, mirror], x, y, 0.5),
                          atol=1e-6)


@pytest.mark.slow
def test_a_bad_init_or_teacher_fails_before_the_data_is_read(fixtures, tmp_path):
    for flag in ("--init", "--teacher"):
        res = _train_tiny(fixtures / "field", tmp_path / "run", flag, tmp_path / "none.pt", "--distill", 0.5)
        assert res.returncode == 2 and "model file not found" in res.stderr, res.stderr
        assert "loading" not in res.stderr and "Traceback" not in res.stderr


@pytest.mark.slow
def test_train_distils_from_teachers_of_any_size(fixtures, tmp_path):
    from croprow_perception.segmentation.model_io import load_checkpoint, save_checkpoint

    save_checkpoint(tmp_path / "t64.pt", _trained_looking(UNetConfig(3, 4, 2, 64), 4))
    save_checkpoint(tmp_path / "t96.pt", _trained_looking(UNetConfig(3, 4, 2, 96), 4))
    field = fixtures / "field"
    flags = ["--stem-stride", 2, "--teacher", tmp_path / "t64.pt"]
    res = _train_tiny(field, tmp_path / "run", *flags, "--teacher", tmp_path / "t96.pt", "--distill", 0.3,
                      "--row-erase", 0.5)
    assert res.returncode == 0, res.stderr
    _, extra = load_checkpoint(tmp_path / "run" / "best.pt")
    assert extra["train_config"]["teachers"] == [str(tmp_path / "t64.pt"), str(tmp_path / "t96.pt")]
    assert extra["train_config"]["distill"] == 0.3 and extra["train_config"]["row_erase"] == 0.5
    for bad_flags, message in ((("--distill", 0), "--distill must be in (0, 1]"),
                               (("--row-erase", 1.5), "--row-erase must be in [0, 1]")):
        bad = _train_tiny(field, tmp_path / "bad", *flags, *bad_flags)
        assert bad.returncode == 2 and message in bad.stderr and "Traceback" not in bad.stderr
    bad = _train_tiny(field, tmp_path / "bad", "--teacher-flip")
    assert bad.returncode == 2 and "--teacher-flip needs a --teacher" in bad.stderr and "Traceback" not in bad.stderr


def test_a_soup_is_the_mean_of_its_networks_weights_and_batchnorm_statistics():
    from croprow_msgs_py.errors import ConfigError
    from croprow_perception.segmentation.train import soup

    config = UNetConfig(3, 4, 2, 64)
    nets = [_trained_looking(config, s) for s in (1, 2, 3)]
    mixed = soup(nets)
    states = [n.state_dict() for n in nets]
    for name, value in mixed.state_dict().items():
        if value.is_floating_point():
            assert torch.allclose(value, sum(st[name] for st in states) / 3, atol=1e-7), name
        else:
            assert torch.equal(value, states[0][name]), name
    assert not mixed.training and mixed.config == config
    assert all(torch.equal(n.state_dict()["head.weight"], st["head.weight"]) for n, st in zip(nets, states))
    x = torch.rand(1, 3, 64, 64)
    with torch.no_grad():
        assert torch.allclose(soup(nets[:1])(x), nets[0](x))  # a soup of one is that network
    with pytest.raises(ConfigError, match="different architectures"):
        soup([nets[0], _trained_looking(UNetConfig(3, 4, 2, 64, stem_stride=2), 1)])
    with pytest.raises(ConfigError, match="at least one"):
        soup([])


@pytest.mark.slow
def test_croprow_soup_writes_a_model_detect_loads_and_refuses_a_mix_in_one_line(fixtures, tmp_path):
    from croprow_perception.segmentation.model_io import load_checkpoint, save_checkpoint

    for s in (1, 2):
        save_checkpoint(tmp_path / f"s{s}.pt", _trained_looking(UNetConfig(3, 4, 2, 64), s), {"epoch": s})
    save_checkpoint(tmp_path / "other.pt", _trained_looking(UNetConfig(3, 4, 2, 96), 3))
    res = subprocess.run(CROPROW + ["soup", str(tmp_path / "s1.pt"), str(tmp_path / "s2.pt"),
                                    "--out-file", str(tmp_path / "soup.pt")],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    model, extra = load_checkpoint(tmp_path / "soup.pt")
    assert extra == {"epoch": 1, "soup_of": [str(tmp_path / "s1.pt"), str(tmp_path / "s2.pt")]}
    a, b = (load_checkpoint(tmp_path / f"s{s}.pt")[0].state_dict() for s in (1, 2))
    assert torch.allclose(model.state_dict()["head.weight"], ((a["head.weight"] + b["head.weight"]) / 2).half().float())
    det = subprocess.run(CROPROW + ["detect", str(fixtures / "field" / "image"), "--model", str(tmp_path / "soup.pt")],
                         capture_output=True, text=True, timeout=300)
    assert det.returncode == 0, det.stderr
    for bad, message in (([tmp_path / "s1.pt", tmp_path / "other.pt"], "different architectures"),
                         ([tmp_path / "s1.pt", tmp_path / "none.pt"], "model file not found")):
        res = subprocess.run(CROPROW + ["soup", *map(str, bad), "--out-file", str(tmp_path / "bad.pt")],
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == 2 and message in res.stderr and "Traceback" not in res.stderr, res.stderr
        assert res.stderr.strip().startswith("croprow:") and not (tmp_path / "bad.pt").exists()
