"""Paper metrics and label-derived ground truth."""
import math

import numpy as np
import pytest

from croprow_perception.evaluation.groundtruth import central_row_from_label
from croprow_perception.evaluation.metrics import (
    LineError,
    autocorrelation,
    block_length,
    bootstrap_interval,
    by_category,
    confidence_report,
    line_error,
    markdown_table,
    paired_difference,
    summarise,
)
from croprow_perception.evaluation.synthetic import converging_rows, row_mask
from croprow_perception.rowline.tsm import RowLine

pytestmark = [pytest.mark.unit]


def _line(lx1, lx2, w=512, h=512):
    return RowLine(lx1, lx2, w, h, 1.0, False)


def test_line_error_in_degrees_and_reference_pixels():
    truth = _line(250, 260)
    pred = _line(250, 270)
    e = line_error("a", pred, truth)
    expected = math.degrees(math.atan(20 / 512) - math.atan(10 / 512))
    assert e.dtheta_deg == pytest.approx(expected)
    assert e.dlx2_px == pytest.approx(10)
    # a 256 px wide image: 5 px there are 10 px at the 512 px reference width
    small = line_error("b", _line(125, 135, 256, 256), _line(125, 130, 256, 256))
    assert small.dlx2_px == pytest.approx(10)


def test_prediction_at_another_resolution_is_rescaled():
    truth = _line(256, 256)
    pred = _line(128, 128, 256, 256)
    assert line_error("a", pred, truth).dlx2_px == pytest.approx(0)


def test_summary_epsilon_and_detection_rate():
    truth = _line(256, 256)
    errs = [line_error("a", _line(256, 256), truth),  # perfect
            line_error("b", _line(256, 266), truth),  # 10 px, some angle
            line_error("c", None, truth)]  # missed
    s = summarise(errs, theta_max=2.0, lx2_max=20.0)
    assert s["detection_rate"] == pytest.approx(2 / 3)
    th = math.degrees(math.atan(10 / 512))
    assert s["dlx2_mean_px"] == pytest.approx(5)
    assert s["dtheta_mean_deg"] == pytest.approx(th / 2)
    terms = 0 + (th / 2.0 + 10 / 20.0) + 2.0
    assert s["epsilon"] == pytest.approx(1 - terms / 6)
    assert summarise([line_error("x", None, truth)])["dtheta_mean_deg"] is None


def test_categories_share_normalisers_and_render():
    truth = _line(256, 256)
    errs = [line_error("a", _line(256, 260), truth, ("all", "sunny")),
            line_error("b", _line(256, 280), truth, ("all", "cloudy"))]
    cats = by_category(errs)
    assert set(cats) == {"all", "sunny", "cloudy"}
    assert cats["sunny"]["lx2_max_px"] == pytest.approx(24)
    assert cats["sunny"]["dlx2_mean_px"] == pytest.approx(4)
    md = markdown_table(cats)
    assert "| sunny | 1 | 100.0 % |" in md


def test_ground_truth_picks_row_nearest_bottom_centre_even_when_rows_touch():
    w = h = 256
    rows = converging_rows(w, h, centre_bottom=0.46, spacing=0.35, count=5, vanish=(0.5, 0.02))
    label = (row_mask(w, h, rows, thickness=0.022) > 0).astype(np.uint8)
    assert label[3:8].any()  # rows meet near the top
    gt = central_row_from_label(label)
    xt, xb = rows[2]
    assert gt.lx2 == pytest.approx(xb, abs=1.0)
    assert gt.lx1 == pytest.approx(xt, abs=2.0)


def test_ground_truth_of_empty_label_is_none():
    assert central_row_from_label(np.zeros((64, 64), np.uint8)) is None


def test_confidence_report_ranks_confidence_against_error():
    # confidence falls as the error grows, except one pair swapped; a miss is left out
    errs = [LineError(f"i{k}", float(k), 2.0 * k, ("all",), 1.0 - 0.05 * k) for k in range(20)]
    errs[3], errs[4] = (LineError("i3", 3.0, 6.0, ("all",), 0.80), LineError("i4", 4.0, 8.0, ("all",), 0.85))
    errs.append(LineError("miss", None, None, ("all",)))
    rep = confidence_report(errs, share=0.1)
    n = 20
    assert rep["spearman_confidence_dtheta"] == pytest.approx(-(1 - 6 * 2 / (n * (n * n - 1))))
    assert rep["least_confident_images"] == 2
    assert rep["least_confident_dtheta_mean_deg"] == pytest.approx(18.5)
    assert rep["others_dtheta_mean_deg"] == pytest.approx(sum(range(18)) / 18)
    same = [LineError(f"i{k}", float(k), 1.0, ("all",), 1.0) for k in range(20)]
    assert confidence_report(same) == {} and confidence_report(errs[:5]) == {}


def test_the_bootstrap_interval_holds_the_mean_repeats_exactly_and_narrows_with_more_images():
    assert bootstrap_interval([0.7] * 30) == pytest.approx((0.7, 0.7))
    assert bootstrap_interval([]) == (None, None)
    v = np.random.default_rng(3).exponential(1.0, 250)
    lo, hi = bootstrap_interval(v)
    assert lo < v.mean() < hi and bootstrap_interval(v) == (lo, hi)
    # the interval of a mean shrinks as 1/sqrt(n): four times the images, about half the width
    lo4, hi4 = bootstrap_interval(np.tile(v, 4))
    assert (hi4 - lo4) / (hi - lo) == pytest.approx(0.5, abs=0.06)
    assert hi - lo == pytest.approx(2 * 1.96 * v.std() / np.sqrt(v.size), rel=0.1)  # the normal approximation


def _ar1(phi: float, n: int, seed: int) -> np.ndarray:
    """A first-order autoregressive series: what the errors of consecutive frames of a drive look like."""
    e = np.random.default_rng(seed).normal(size=n)
    x = np.empty(n)
    x[0] = e[0] / np.sqrt(1 - phi * phi)
    for i in range(1, n):
        x[i] = phi * x[i - 1] + e[i]
    return x


def test_the_autocorrelation_of_known_series():
    assert autocorrelation([1.0, -1.0] * 50, 2) == pytest.approx([-0.99, 0.98])
    assert autocorrelation([2.0] * 10, 3).tolist() == [0.0, 0.0, 0.0]
    assert autocorrelation(_ar1(0.8, 20000, 1), 2) == pytest.approx([0.8, 0.64], abs=0.02)


def test_blocks_follow_the_serial_correlation_and_widen_the_interval_as_it_requires():
    # independent values: mostly single values (an estimate from 250 values: seeds 0–29 give 1–7, median 1);
    # a drive-like series (phi 0.8): long blocks
    blocks = [block_length(np.random.default_rng(s).normal(size=250)) for s in range(30)]
    assert np.median(blocks) == 1 and sum(b <= 3 for b in blocks) >= 25
    assert block_length([1.0] * 50) == 1 and block_length([1.0, 2.0]) == 1
    x = _ar1(0.8, 2000, 2)
    b = block_length(x)
    assert 10 <= b <= 3 * np.sqrt(x.size)
    # the mean of such a series varies sqrt((1 + phi) / (1 - phi)) = 3x as much as independent values'
    lo1, hi1 = bootstrap_interval(x)
    lo, hi = bootstrap_interval(x, block=b)
    assert (hi - lo) / (hi1 - lo1) == pytest.approx(3.0, rel=0.25)
    # block 1 is the plain bootstrap, draw for draw; a block is at most a third of the values
    v = np.random.default_rng(3).exponential(1.0, 250)
    assert bootstrap_interval(v, block=1) == bootstrap_interval(v)
    assert bootstrap_interval(v[:6], block=50) == bootstrap_interval(v[:6], block=2)


def test_a_paired_difference_counts_only_images_both_detected():
    truth = _line(256, 256)
    errs = [line_error(str(i), _line(256, 256 + i), truth) for i in range(5)] + [line_error("5", None, truth)]
    base = {e.name: (e.dtheta_deg + 0.5, e.dlx2_px + 2.0) for e in errs if e.detected}
    base["4"] = None  # the baseline missed image 4; image 5 this run missed; image 9 only the baseline has
    base["9"] = (1.0, 1.0)
    d = paired_difference(errs, base)
    assert d["images"] == 4 and (d["dtheta_better"], d["dtheta_worse"]) == (4, 0)
    assert d["dtheta_diff_deg"] == pytest.approx(-0.5) and d["dlx2_diff_px"] == pytest.approx(-2.0)
    assert d["dtheta_diff_interval_deg"] == pytest.approx((-0.5, -0.5))
    assert paired_difference(errs, {}) == {"images": 0}
