"""The wrapper-free numpy paths after the U-Net give what numpy's own functions give (they were made to
cut the per-frame cost, not to change an answer)."""
import numpy as np
import pytest
import torch

from croprow_perception.curve import _fit, _median, _row_picker, _solve, linspace
from croprow_perception.model_io import MEAN, STD, to_input


@pytest.mark.parametrize("start, stop, num", [(-1.0, 9.3, 400), (2.5, 7.0, 4), (0.3, 0.3, 5), (1.25, 6.8, 12),
                                              (2.5, 7.0, 1), (7.0, -3.0, 2)])
def test_linspace_is_numpys_to_the_bit(start, stop, num):
    assert np.array_equal(linspace(start, stop, num), np.linspace(start, stop, num))


@pytest.mark.parametrize("n", [1, 2, 7, 150, 151])
def test_median_is_numpys(n):
    a = np.random.default_rng(n).normal(size=n)
    assert _median(a) == np.median(a)


def test_small_solves_match_lapack_and_refuse_singular_systems():
    rng = np.random.default_rng(3)
    for n in (2, 3):
        for _ in range(50):
            a = rng.normal(size=(n, n))
            m = a @ a.T + 0.1 * np.eye(n)
            v = rng.normal(size=n)
            assert np.allclose(_solve(m.tolist(), v.tolist()), np.linalg.solve(m, v), rtol=1e-9, atol=1e-12)
    assert _solve([[1.0, 2.0], [2.0, 4.0]], [1.0, 2.0]) is None
    assert _solve([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]], [1.0, 2.0, 3.0]) is None
    assert _solve([[np.inf, 0.0], [0.0, 1.0]], [1.0, 1.0]) is None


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
    assert np.allclose(_fit(x, y, w, prior, 10.0), _ridge_fit(x, y, w, prior), rtol=1e-8, atol=1e-10)


def test_a_curvature_over_its_bound_is_held_there_and_the_line_refitted():
    x = np.linspace(1.2, 7.0, 60)
    y = 0.5 * 0.5 * x * x  # κ = 0.5, bound 0.25
    w = np.ones_like(x)
    a, b, c = _fit(x, y, w, 0.0, 0.25)
    assert c == 0.25
    ref = np.polyfit(x, y - 0.5 * c * x * x, 1)
    assert np.allclose([b, a], ref, rtol=1e-8)


def test_consecutive_rows_are_cut_as_views():
    assert _row_picker(np.array([4, 5, 6, 7])) == slice(4, 8)
    gaps = np.array([4, 6, 7])
    assert _row_picker(gaps) is gaps
    assert _row_picker(np.array([], np.intp)).size == 0


def test_the_network_input_is_the_normalised_image_in_either_layout():
    rgb = np.random.default_rng(1).integers(0, 256, (2, 40, 56, 3), dtype=np.uint8)
    expected = torch.from_numpy(((rgb.astype(np.float32) - MEAN) / STD).transpose(0, 3, 1, 2).copy())
    fast = to_input(rgb, channels_last=True)
    assert fast.is_contiguous(memory_format=torch.channels_last)
    assert to_input(rgb).is_contiguous()
    assert torch.equal(fast, expected) and torch.equal(to_input(rgb), expected)
    assert torch.equal(to_input(rgb[0], channels_last=True), expected[:1])
