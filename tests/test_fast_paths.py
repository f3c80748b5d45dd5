"""The wrapper-free numpy paths after the U-Net give what numpy's own functions give (they were made to
cut the per-frame cost, not to change an answer)."""
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from croprow_perception.ground.curve import fit_quadratic, linspace, median_1d, row_picker, solve_small
from croprow_perception.segmentation.model_io import MEAN, STD, to_input

pytestmark = [pytest.mark.unit]


@pytest.mark.parametrize("start, stop, num", [(-1.0, 9.3, 400), (2.5, 7.0, 4), (0.3, 0.3, 5), (1.25, 6.8, 12),
                                              (2.5, 7.0, 1), (7.0, -3.0, 2)])
def test_linspace_is_numpys_to_the_bit(start, stop, num):
    assert np.array_equal(linspace(start, stop, num), np.linspace(start, stop, num))


@pytest.mark.parametrize("n", [1, 2, 7, 150, 151])
def test_median_is_numpys(n):
    a = np.random.default_rng(n).normal(size=n)
    assert median_1d(a) == np.median(a)


def test_small_solves_match_lapack_and_refuse_singular_systems():
    rng = np.random.default_rng(3)
    for n in (2, 3):
        for _ in range(50):
            a = rng.normal(size=(n, n))
            m = a @ a.T + 0.1 * np.eye(n)
            v = rng.normal(size=n)
            assert np.allclose(solve_small(m.tolist(), v.tolist()), np.linalg.solve(m, v), rtol=1e-9, atol=1e-12)
    assert solve_small([[1.0, 2.0], [2.0, 4.0]], [1.0, 2.0]) is None
    assert solve_small([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]], [1.0, 2.0, 3.0]) is None
    assert solve_small([[np.inf, 0.0], [0.0, 1.0]], [1.0, 1.0]) is None


def _ridge_fit(x, y, w, prior):
    a = np.stack([np.ones_like(x), x, 0.5 * x * x], axis=1)
    lhs = a.T @ (a * w[:, None]) + np.diag([0.0, 0.0, prior * w.sum()])
    return np.linalg.solve(lhs, (a * w[:, None]).T @ y)


@pytest.mark.parametrize("prior", [0.0, 0.01, 1e6])
def test_the_curve_fit_is_the_ridge_least_squares_solution(prior):
    rng = np.random.default_rng(5)
    x = rng.uniform(1.2, 7.0, 120)
    y = 0.1 + 0.05 * x + 0.5 * 0.04 * x * x + rng.normal(0, 0.01, x.size)
    w = rng.uniform(0.5, 3.0, x.size)
    assert np.allclose(fit_quadratic(x, y, w, prior, 10.0), _ridge_fit(x, y, w, prior), rtol=1e-8, atol=1e-10)


def test_a_curvature_over_its_bound_is_held_there_and_the_line_refitted():
    x = np.linspace(1.2, 7.0, 60)
    y = 0.5 * 0.5 * x * x  # κ = 0.5, bound 0.25
    w = np.ones_like(x)
    a, b, c = fit_quadratic(x, y, w, 0.0, 0.25)
    assert c == 0.25
    ref = np.polyfit(x, y - 0.5 * c * x * x, 1)
    assert np.allclose([b, a], ref, rtol=1e-8)


def test_consecutive_rows_are_cut_as_views():
    assert row_picker(np.array([4, 5, 6, 7])) == slice(4, 8)
    gaps = np.array([4, 6, 7])
    assert row_picker(gaps) is gaps
    assert row_picker(np.array([], np.intp)).size == 0


def test_the_network_input_is_the_normalised_image_in_either_layout():
    rgb = np.random.default_rng(1).integers(0, 256, (2, 40, 56, 3), dtype=np.uint8)
    expected = torch.from_numpy(((rgb.astype(np.float32) - MEAN) / STD).transpose(0, 3, 1, 2).copy())
    fast = to_input(rgb, channels_last=True)
    assert fast.is_contiguous(memory_format=torch.channels_last)
    assert to_input(rgb).is_contiguous()
    assert torch.equal(fast, expected) and torch.equal(to_input(rgb), expected)
    assert torch.equal(to_input(rgb[0], channels_last=True), expected[:1])



def _cv2_input(rgb, size):
    return to_input(cv2.resize(rgb, size, interpolation=cv2.INTER_AREA), channels_last=True)


@pytest.mark.parametrize("h, w, size", [(360, 640, (192, 192)), (720, 1280, (192, 192)), (512, 512, (192, 192)),
                                        (480, 640, (256, 256)), (200, 199, (192, 192)), (192, 640, (192, 192)),
                                        (1000, 259, (37, 37)), (17, 31, (16, 16)), (180, 320, (224, 160)),
                                        (360, 640, (224, 160)), (512, 512, (224, 160)), (180, 320, (256, 112)),
                                        (512, 512, (256, 112))])
def test_the_compiled_area_resize_is_cv2s_inter_area_then_to_input_bit_for_bit(h, w, size):
    """Its weights, float32 sums in OpenCV's order and rounding half to even: the network sees the same
    numbers (camera frames, CRDLD's squares, one axis not reduced, an odd factor, a tiny frame, a
    non-square input from a 1/4- and a 1/2-scale camera frame and from a square)."""
    from croprow_perception.segmentation.input_kernels import area_resize, normalise

    rng = np.random.default_rng(h * w)
    noise = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    smooth = cv2.GaussianBlur(noise, (0, 0), 3)  # sums landing near .5 are where a rounding would differ
    ones = np.ones(3, np.float32)
    for rgb in (noise, smooth, np.full((h, w, 3), 255, np.uint8), np.zeros((h, w, 3), np.uint8)):
        pixels = area_resize(rgb, *size)
        assert np.array_equal(pixels, cv2.resize(rgb, size, interpolation=cv2.INTER_AREA).astype(np.float32))
        got = torch.from_numpy(normalise(pixels, ones, MEAN, STD))[None].permute(0, 3, 1, 2)
        assert torch.equal(got, _cv2_input(rgb, size))


def test_the_compiled_normalisation_applies_each_channels_gain_and_clips():
    """The blue lift as three broadcast ops would do it, in one pass: gains, clipping to 0–255,
    normalisation — within a rounding of float32 (the product is rounded once, not twice)."""
    from croprow_perception.segmentation.input_kernels import normalise
    from croprow_perception.segmentation.model_io import MEAN_T, STD_T

    pixels = np.random.default_rng(3).integers(0, 256, (112, 256, 3)).astype(np.float32)
    gains = np.array([0.85, 0.85, 1.3], np.float32)  # blue × 1.53 over red and green, their mean 1: some clip
    got = torch.from_numpy(normalise(pixels, gains, MEAN, STD)).permute(2, 0, 1)[None]
    px = torch.from_numpy(pixels).permute(2, 0, 1)[None]
    expected = ((px * torch.from_numpy(gains).view(1, 3, 1, 1)).clamp(0, 255) - MEAN_T) / STD_T
    assert torch.allclose(got, expected, atol=1e-6, rtol=0)
    assert float(got[0, 2].max()) == pytest.approx((255 - MEAN[2]) / STD[2])  # clipped at 255


@pytest.fixture(scope="module")
def detector():
    from croprow_perception.detector import CropRowDetector, DetectorConfig

    return CropRowDetector(DetectorConfig(threads=1))


@pytest.mark.parametrize("shape", [(360, 640), (384, 384), (100, 120), (720, 1280)])
def test_the_detector_input_is_cv2s_for_every_frame_size_and_layout(detector, shape):
    """The compiled pass for a reduction by a factor that is not an integer; cv2 for the rest (an integer
    factor: its fast path rounds otherwise; an enlargement); a mirrored view is made contiguous first."""
    rgb = np.random.default_rng(7).integers(0, 256, (*shape, 3), dtype=np.uint8)
    for frame in (rgb, rgb[:, ::-1]):
        x = detector.prepare(frame)
        assert x.is_contiguous(memory_format=torch.channels_last)
        assert torch.equal(x, _cv2_input(np.ascontiguousarray(frame), detector.size))


# the compiled loops (croprow_perception/*/*_kernels.py) against the numpy code they replaced

def _numpy_line_scan_sums(mask, ax, ay, b, c):
    h_img, w_img = mask.shape
    px = np.arange(b, c + 1, dtype=np.float32)
    rows = np.arange(int(ay), h_img)
    t = (rows.astype(np.float32) - ay) / max(1.0, (h_img - 1 - ay))
    xi = np.rint(ax + (px[:, None] - ax) * t[None, :]).astype(np.intp)
    np.clip(xi, 0, w_img - 1, out=xi)
    return mask[rows[None, :], xi].sum(axis=1)


@pytest.mark.parametrize("seed", range(6))
def test_line_scan_sums_are_the_float32_gathers_to_the_bit(seed):
    from croprow_perception.rowline.tsm_kernels import line_scan_sums

    rng = np.random.default_rng(seed)
    mask = (rng.random((96 + 32 * seed, 160)) > 0.7).astype(np.float32)
    for _ in range(20):
        ax, ay = float(rng.uniform(-20, 180)), float(rng.integers(0, 60))
        b, c = sorted(int(v) for v in rng.integers(0, 160, 2))
        assert np.array_equal(line_scan_sums(mask, ax, ay, b, c), _numpy_line_scan_sums(mask, ax, ay, b, c))


def _numpy_band_sums(csum, centres, half):
    n, w1 = csum.shape
    with np.errstate(invalid="ignore"):
        lo = np.floor(centres - half).astype(np.intp)
        hi = np.floor(centres + half).astype(np.intp) + 1
    base = np.arange(0, n * w1, w1)
    lo = np.minimum(np.maximum(lo, 0), w1 - 1) + base
    hi = np.minimum(np.maximum(hi, 0), w1 - 1) + base
    return csum.ravel().take(hi) - csum.ravel().take(lo)


def test_band_sums_match_numpy_inside_outside_and_on_non_finite_centres():
    from croprow_perception.ground.curve_kernels import band_range_sums
    from croprow_perception.rowline.tsm import row_sums

    rng = np.random.default_rng(1)
    mask = rng.random((50, 120)) > 0.5
    csum, csum_u = row_sums(mask)
    centres = rng.uniform(-40, 160, (30, 50))
    centres[0, :4] = [np.nan, np.inf, -np.inf, 1e30]  # as numpy casts them: column 0, nothing summed
    half = rng.uniform(0.2, 9.0, 50)
    for s in (csum, csum_u):
        assert np.array_equal(band_range_sums(s, centres, half), _numpy_band_sums(s, centres, half))
    assert not band_range_sums(csum, centres, half)[0, :4].any()


@pytest.mark.parametrize("seed", range(4))
def test_the_sharpest_seed_profile_is_the_bincount_histogram_with_most_squared_counts(seed):
    from croprow_perception.ground.curve_kernels import sharpest_profile

    rng = np.random.default_rng(seed)
    x = rng.uniform(1.2, 2.5, 900)
    y = np.where(rng.random(900) < 0.5, 0.2 + 0.1 * x, -0.5 + 0.1 * x) + rng.normal(0, 0.02, 900)  # two rows
    y[:100] = rng.uniform(-3, 3, 100)  # and weeds, some outside ±2 m
    angles = np.radians(np.arange(-40.0, 40.1, 6.0))
    tan, cos, n_bins = np.tan(angles), np.cos(angles), 133
    d = (y[None, :] - x[None, :] * tan[:, None]) * cos[:, None]
    d = np.floor((d + 2.0) / 0.03)
    hist = np.stack([np.bincount(row[(row >= 0) & (row < n_bins)].astype(int), minlength=n_bins) for row in d])
    k, profile = sharpest_profile(x, y, tan, cos, 2.0, 0.03, n_bins)
    assert k == int(np.argmax((hist.astype(float) ** 2).sum(axis=1))) and np.array_equal(profile, hist[k])
    assert abs(angles[k] - np.arctan(0.1)) < np.radians(6)


def test_band_centroids_and_cover_match_numpy():
    from croprow_perception.ground.curve_kernels import band_centroids, band_cover
    from croprow_perception.rowline.tsm import row_sums
    from croprow_perception.rowline.tsm_kernels import cumulative_row_sums

    rng = np.random.default_rng(2)
    mask = rng.random((60, 100)) > 0.6
    csum, csum_u = cumulative_row_sums(mask)
    m = mask.astype(np.int64)
    assert np.array_equal(csum[:, 1:], np.cumsum(m, axis=1)) and not csum[:, 0].any()
    assert np.array_equal(csum_u[:, 1:], np.cumsum(m * np.arange(100), axis=1))
    assert all(np.array_equal(a, b) for a, b in zip(row_sums(mask.astype(np.float32)), (csum, csum_u)))
    centre, half = rng.uniform(-10, 110, 60), rng.uniform(0.5, 6.0, 60)
    mass, cu = band_centroids(csum, csum_u, centre, half)
    want_m, want_u = _numpy_band_sums(csum, centre[None], half)[0], _numpy_band_sums(csum_u, centre[None], half)[0]
    assert np.array_equal(mass, want_m)
    seen = want_m > 0
    assert np.array_equal(np.isnan(cu), ~seen) and np.allclose(cu[seen], want_u[seen] / want_m[seen])
    cx, s = 50.0, rng.uniform(0.005, 0.03, 60)
    y, shifts = rng.normal(0, 0.2, 60), np.linspace(-1.0, 1.0, 41)
    centres = cx - (y[None, :] + shifts[:, None]) / s[None, :]
    inside = (centres >= 0) & (centres <= 99)
    cover = np.minimum(_numpy_band_sums(csum, centres, half) / (2 * half[None, :] + 1), 1.0)
    want = (cover * inside).sum(axis=1) / np.maximum(inside.sum(axis=1), 1)
    assert np.allclose(band_cover(csum, cx, y, s, shifts, half, 100), want, rtol=1e-12, atol=0)


@pytest.mark.parametrize("rot", [0.0, 0.07, -0.4])
def test_a_round_of_the_curve_fit_is_the_numpy_code_it_replaced_to_the_bit(rot):
    """``band_points`` and ``curve_residuals`` against ``fit_ground_row``'s arithmetic as array code: which
    rows count, their points, turned, their weights, the residuals — the same bits."""
    from croprow_perception.ground.curve import rotate
    from croprow_perception.ground.curve_kernels import band_centroids, band_points, curve_residuals
    from croprow_perception.rowline.tsm_kernels import cumulative_row_sums

    rng = np.random.default_rng(5)
    mask = rng.random((80, 120)) > 0.7
    csum, csum_u = cumulative_row_sums(mask)
    gx, s = np.linspace(7.0, 1.2, 80), np.linspace(0.03, 0.004, 80)
    centre, keep, cx, band = rng.uniform(-5, 125, 80), rng.random(80) > 0.2, 60.0, 0.06
    half = band / s
    mass, cu = band_centroids(csum, csum_u, centre, half)
    ok = (mass > 0.5) & keep & (gx <= 5.0)
    x_want, y_want = gx[ok], (cx - cu[ok]) * s[ok]
    xt_want, yt_want = rotate(x_want, y_want, rot)
    w_want = np.minimum(mass[ok], 2 * half[ok]) * (s[0] / s[ok])
    idx, x, y, xt, yt, w = band_points(csum, csum_u, centre, s, gx, keep, cx, band, 5.0, 0.5, math.cos(rot),
                                       math.sin(rot))
    assert ok.sum() > 20 and np.array_equal(idx, np.nonzero(ok)[0])
    for got, want in ((x, x_want), (y, y_want), (xt, xt_want), (yt, yt_want), (w, w_want)):
        assert np.array_equal(got.view(np.uint64), want.view(np.uint64))
    a, b, c = 0.03, -0.11, 0.021
    want = np.abs(yt - (a + b * xt + 0.5 * c * xt ** 2))
    assert np.array_equal(curve_residuals(xt, yt, a, b, c).view(np.uint64), want.view(np.uint64))


@pytest.mark.parametrize("rot", [0.05, -0.3, 0.8])
def test_the_rotated_curve_is_numpys_rotation_sort_and_interpolation(rot):
    from croprow_perception.ground.curve import rotate
    from croprow_perception.ground.curve_kernels import rotated_curve_y

    a, b, c = 0.1, 0.2, 0.04
    xs, gx = np.linspace(-1.0, 12.0, 400), np.linspace(1.2, 7.0, 150)
    x0, y0 = rotate(xs, a + b * xs + 0.5 * c * xs * xs, -rot)
    order = np.argsort(x0)
    assert np.allclose(rotated_curve_y(a, b, c, rot, gx, xs), np.interp(gx, x0[order], y0[order]), rtol=0,
                       atol=1e-12)


def _numpy_refine(csum, csum_u, top, bottom, r, iterations, min_rows):
    h, w1 = csum.shape
    ys = np.arange(h)
    for it in range(iterations):
        centre = np.clip(np.rint(top + (bottom - top) * ys / (h - 1)), -r - 1, w1 + r).astype(np.intp)
        lo, hi = np.clip(centre - r, 0, w1 - 1), np.clip(centre + r + 1, 0, w1 - 1)
        mass = (csum[ys, hi] - csum[ys, lo]).astype(np.float64)
        keep = mass > 0.5
        if keep.sum() < min_rows:
            return None
        cx = (csum_u[ys, hi] - csum_u[ys, lo])[keep] / mass[keep]
        yk, wk = ys[keep].astype(np.float64), np.ones(int(keep.sum()))  # each image row one vote
        if it > 0:
            wk = wk * (np.abs(cx - (top + (bottom - top) * yk / (h - 1))) < max(1.5, 0.5 * r))
        if wk.sum() <= 0:
            return None
        a, b = np.polyfit(yk, cx, 1, w=np.sqrt(wk))
        top, bottom = b, a * (h - 1) + b
    return top, bottom


@pytest.mark.parametrize("seed", range(5))
def test_the_refinement_is_the_weighted_least_squares_line(seed):
    from croprow_perception.rowline.tsm import row_sums
    from croprow_perception.rowline.tsm_kernels import refine_fit

    rng = np.random.default_rng(seed)
    h, w = 120, 160
    ys = np.arange(h)
    centre = 70 + 0.3 * ys + rng.normal(0, 1.5, h)
    mask = np.abs(np.arange(w)[None, :] - centre[:, None]) < 3 + 2 * rng.random((h, 1))
    mask &= rng.random((h, w)) > 0.3  # broken, as the network's masks are
    mask[:, 10:14] |= rng.random((h, 4)) > 0.5  # a neighbour row outside the band
    csum, csum_u = row_sums(mask)
    got = refine_fit(csum, csum_u, 60.0, 110.0, 6, 3, 12)
    assert got[0] and np.allclose(got[1:], _numpy_refine(csum, csum_u, 60.0, 110.0, 6, 3, 12), rtol=0, atol=1e-9)
    assert not refine_fit(csum, csum_u, -500.0, -500.0, 6, 3, 12)[0]  # no row in the band: nothing found


def test_after_the_detector_starts_no_frame_waits_for_a_compile():
    """Every kernel is compiled at start-up for the types the frames bring (a new type would compile
    on a frame: ≈ 0.3–1 s of no line); the rare paths too — the parallel-row search, remembered points."""
    from croprow_perception.detector import KERNEL_MODULES, CropRowDetector, DetectorConfig
    from croprow_perception.evaluation.synthetic import field_image
    from croprow_perception.ground.curve import CurveParams

    detector = CropRowDetector(DetectorConfig(threads=1))
    kernels = {n: getattr(m, n) for m in KERNEL_MODULES for n in dir(m)  # the helpers are compiled into these
               if hasattr(getattr(m, n), "signatures") and not n.startswith("_")}
    compiled = {n: len(k.signatures) for n, k in kernels.items()}
    package = Path(KERNEL_MODULES[0].__file__).parents[1]  # every *_kernels module is warmed up
    assert {Path(m.__file__) for m in KERNEL_MODULES} == set(package.glob("*/*_kernels.py"))
    assert compiled and all(compiled.values())
    frame = field_image()
    readonly = np.frombuffer(frame.tobytes(), np.uint8).reshape(frame.shape)  # as a message's buffer may be
    assert not readonly.flags.writeable
    for view in (frame[:, ::-1], readonly):
        detector.segment(view)
    prob = detector.segment(frame)
    for nearest in (True, False):  # integer settings (as a user may give them) are floats to the kernels
        detector.curve = CurveParams(nearest_row=nearest, min_mass=1 if nearest else 0.5, band_m=0.15)
        memory = None
        for shift in (0, 9, -9):
            det = detector.locate(np.roll(prob, shift, axis=1), (1280, 720), remembered=memory)
            memory = det.ground.inliers[::2] if det.ground is not None else None
        assert det.line is not None and memory is not None
    assert {n: len(k.signatures) for n, k in kernels.items()} == compiled


@pytest.mark.parametrize("h, w", [(112, 256), (160, 224), (37, 41)])
def test_the_compiled_colour_checks_are_the_grid_statistics_they_replaced(h, w):
    """The same statistics as torch code on the grid (every 4th pixel each way): mean colour, relative chroma."""
    from croprow_perception.segmentation.colour import CHROMA_STEP
    from croprow_perception.segmentation.input_kernels import grid_colour

    rng = np.random.default_rng(h + w)
    for pixels in (rng.uniform(0, 255, (h, w, 3)).astype(np.float32), np.full((h, w, 3), 0.5, np.float32)):
        grid = torch.from_numpy(pixels).permute(2, 0, 1)[None, :, ::CHROMA_STEP, ::CHROMA_STEP].double()
        centre = grid.mean((2, 3), keepdim=True)
        dev = grid - centre
        chroma = (dev - dev.mean(1, keepdim=True)).abs().mean() / grid.mean().clamp_min(1.0)
        got = grid_colour(pixels, CHROMA_STEP)
        np.testing.assert_allclose(got, [*centre.flatten().tolist(), float(chroma)], rtol=1e-9, atol=1e-12)
