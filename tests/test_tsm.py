"""Triangle Scan Method on synthetic masks with known answers."""
import math
from dataclasses import replace

import numpy as np
import pytest

from croprow_perception.evaluation.synthetic import converging_rows, row_mask
from croprow_perception.rowline.tsm import RowLine, TSMParams, line_support, triangle_scan

pytestmark = [pytest.mark.unit]

PLAIN = TSMParams(refine=False, anchor_candidates=1, wide_scan_below=0.0, near_strip_start=0.0, strip_scale=0.2,
                  fallback_min_confidence=0.0)  # the paper's TSM


@pytest.mark.parametrize("size", [(256, 256), (512, 512), (640, 360)])
def test_vertical_central_row(size):
    w, h = size
    mask = row_mask(w, h, [(0.54 * (w - 1), 0.54 * (w - 1))])
    line = triangle_scan(mask)
    assert line is not None and not line.anchor_fallback
    assert abs(line.lx1 - 0.54 * (w - 1)) < 1.0
    assert abs(line.lx2 - 0.54 * (w - 1)) < 1.0
    assert abs(line.theta_deg) < 0.3
    assert line.confidence > 0.8


# plain TSM takes the strip's column peak as the top point, a bias of slope·h/2 that refinement removes
@pytest.mark.parametrize("params,tol,dtheta", [(TSMParams(), 0.6, 0.2), (PLAIN, 4.0, 1.0)])
def test_slanted_row_among_neighbours(params, tol, dtheta):
    w = h = 512
    rows = converging_rows(w, h, centre_bottom=0.58, spacing=0.45, count=3)
    mask = row_mask(w, h, rows)
    line = triangle_scan(mask, params)
    xt, xb = rows[1]
    assert abs(line.lx2 - xb) < tol
    assert abs(line.lx1 - xt) < tol * 2
    truth = math.degrees(math.atan((xb - xt) / h))
    assert abs(line.theta_deg - truth) < dtheta
    assert line.refined == params.refine


def test_refinement_beats_plain_tsm_on_a_sloped_row():
    w = h = 512
    errs = {}
    for name, params in (("plain", PLAIN), ("refined", TSMParams())):
        e = []
        for xb in np.linspace(200, 340, 15):
            xt = 277 + (xb - 277) * 0.2
            line = triangle_scan(row_mask(w, h, [(xt, xb)]), params)
            e.append(abs(line.lx2 - xb))
        errs[name] = np.mean(e)
    assert errs["refined"] < errs["plain"]


def test_anchor_fallback_when_top_strip_is_empty():
    w = h = 512
    mask = row_mask(w, h, [(270.0, 300.0)], top=0.45)  # nothing in the top 20 %
    line = triangle_scan(mask, PLAIN)
    assert line.anchor_fallback
    assert line.anchor_y == 0
    # the preset anchor (277 at 512 px) is where the line starts
    assert abs(line.lx1 - 277 / 512 * (w - 1)) < 1.0
    # the authors' variant moves the strip down instead and finds the real row start
    shifted = triangle_scan(mask, replace(PLAIN, anchor_shift_steps=3))
    assert not shifted.anchor_fallback and shifted.anchor_y > 0
    assert abs(shifted.lx2 - 300) < 3


def test_weak_top_column_below_threshold_uses_preset():
    w = h = 512
    mask = row_mask(w, h, [(250.0, 300.0)])
    strip = int(0.2 * h)
    keep = int(0.3 * strip)  # only 30 % of the strip height is row: below the 0.4·h threshold
    mask[keep:strip] = 0
    assert triangle_scan(mask, PLAIN).anchor_fallback
    assert not triangle_scan(mask, replace(PLAIN, anchor_threshold=0.2)).anchor_fallback


@pytest.mark.parametrize("frac", [190 / 512, 350 / 512])
@pytest.mark.parametrize("params,tol", [(PLAIN, 4.0), (TSMParams(), 1.0)])
def test_rows_at_the_begin_and_cease_limits(frac, params, tol):
    w = h = 512
    xb = frac * (w - 1)
    line = triangle_scan(row_mask(w, h, [(277.0, xb)]), params)
    assert abs(line.lx2 - xb) < tol


def test_row_outside_bc_is_clamped_by_plain_tsm_and_found_by_wide_scan():
    w = h = 512
    mask = row_mask(w, h, [(250.0, 80.0)])
    plain = triangle_scan(mask, PLAIN)
    assert plain is None or plain.lx2 >= 190 / 512 * (w - 1) - 1  # plain TSM cannot reach x = 80
    wide = triangle_scan(mask, TSMParams(wide_scan_below=0.3))
    assert abs(wide.lx2 - 80) < 3
    default = triangle_scan(mask)  # the B..C winner is weaker than 0.1, so the default falls back too
    assert abs(default.lx2 - 80) < 3 and default.confidence > 0.1


def test_empty_mask_and_noise_give_no_row():
    assert triangle_scan(np.zeros((256, 256), np.float32)) is None
    speckle = np.zeros((256, 256), np.float32)
    speckle[::37, ::41] = 1.0
    assert triangle_scan(speckle) is None


def test_probabilities_are_thresholded():
    w = h = 256
    prob = row_mask(w, h, [(128.0, 128.0)]) * 0.9 + 0.3  # background 0.3 < 0.5
    line = triangle_scan(prob)
    assert abs(line.lx2 - 128) < 1


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="2-D"):
        triangle_scan(np.zeros((10, 10, 3)))
    with pytest.raises(ValueError, match="begin"):
        TSMParams(begin=0.8, cease=0.3)
    with pytest.raises(ValueError, match="strip_scale"):
        TSMParams(strip_scale=0)


def test_resolution_independent():
    lines = []
    for w, h in ((256, 256), (1024, 1024)):
        rows = converging_rows(w, h, 0.55, 0.4, 3)
        ln = triangle_scan(row_mask(w, h, rows))
        lines.append((ln.lx2 / (w - 1), ln.theta_deg))
    assert abs(lines[0][0] - lines[1][0]) < 0.005
    assert abs(lines[0][1] - lines[1][1]) < 0.5


def test_scaled_line_keeps_the_angle_in_a_squeezed_frame():
    ln = RowLine(100.0, 150.0, 256, 256, 1.0, False)
    big = ln.scaled(1280, 720)
    assert big.lx2 == pytest.approx(750.0)
    assert big.theta_deg == pytest.approx(math.degrees(math.atan(250 / 720)))


def test_multi_anchor_ignores_a_strong_column_without_a_row_below():
    w = h = 256
    mask = row_mask(w, h, [(150.0, 150.0)], top=0.12)  # the row starts a little below the top edge
    mask[0:51, 2:8] = 1.0  # a dense blob in the anchor strip (e.g. far row ends piling up at the edge)
    paper = triangle_scan(mask, TSMParams(anchor_candidates=1, near_strip_start=0.0))
    assert abs(paper.lx1 - 150) > 50  # the paper's single anchor follows the blob
    multi = triangle_scan(mask, TSMParams(anchor_candidates=3, near_strip_start=0.0))
    assert abs(multi.lx1 - 150) < 1.5 and abs(multi.lx2 - 150) < 1.5
    near = triangle_scan(mask)  # default: the near-strip anchor's line scores far better
    assert abs(near.lx1 - 150) < 1.5 and abs(near.lx2 - 150) < 1.5


def _refine_by_gathering(mask, top, bottom, p):
    """The refinement written out plainly: gather each image row's band, centroid, line fit with each
    image row one vote."""
    h, w = mask.shape
    r = max(2, int(round(p.refine_band * w)))
    for it in range(p.refine_iterations):
        ys, cx, wk = [], [], []
        for y in range(h):
            c = int(np.rint(top + (bottom - top) * y / (h - 1)))
            cols = np.arange(max(c - r, 0), min(c + r, w - 1) + 1)
            vals = mask[y, cols] if cols.size else np.zeros(0)
            if vals.sum() > 0.5:
                x = float((vals * cols).sum() / vals.sum())
                wt = 1.0
                if it > 0 and abs(x - (top + (bottom - top) * y / (h - 1))) >= max(1.5, 0.5 * r):
                    wt = 0.0
                ys.append(y), cx.append(x), wk.append(wt)
        a, b = np.polyfit(np.array(ys, float), np.array(cx), 1, w=np.sqrt(wk))
        top, bottom = b, a * (h - 1) + b
    return top, bottom


def test_refinement_from_row_sums_equals_gathering_the_band():
    from croprow_perception.rowline.tsm import refine_line, row_sums

    rng = np.random.default_rng(3)
    mask = row_mask(128, 96, converging_rows(128, 96, centre_bottom=0.55, spacing=0.3, count=5)).astype(np.float32)
    mask = np.maximum(mask, (rng.random(mask.shape) < 0.03).astype(np.float32))  # speckle
    mask[60:70] = 0  # a gap across all rows
    p = TSMParams()
    for top, bottom in ((60.0, 55.0), (75.0, 95.0), (-3.0, 2.0)):  # on a row, between rows, off the image edge
        got = refine_line(mask, top, bottom, p, row_sums(mask))
        want = _refine_by_gathering(mask, top, bottom, p)
        assert got is not None and got == pytest.approx(want, abs=1e-6)
    line = triangle_scan(mask, p)
    assert line == triangle_scan(mask, p, row_sums(mask > p.mask_threshold))


def test_line_support_is_the_mean_probability_along_the_line_from_the_anchor_down():
    w, h = 64, 40
    prob = np.zeros((h, w), np.float32)
    prob[:, 30] = 0.8
    assert line_support(prob, 30.0, 30.0, 0) == pytest.approx(0.8)
    prob[30:, 30] = 0.0  # the last quarter of the rows sees no row
    assert line_support(prob, 30.0, 30.0, 0) == pytest.approx(0.6)
    assert line_support(prob, 30.0, 30.0, 10) == pytest.approx(0.8 * 20 / 30)  # rows above the anchor left out
    # a line leaving the image counts nothing where it is outside: half its rows lie left of x = 0
    prob[:] = 1.0
    assert line_support(prob, -40.0, 39.0, 0) == pytest.approx(20 / 40)
    assert line_support(prob, 30.0, 30.0, h) == 0.0  # no rows
    # a broken map: over 1 is capped, a NaN on the line gives 0 (a bad frame for the controller), never NaN
    assert line_support(prob * 5, 30.0, 30.0, 0) == 1.0
    prob[20, 30] = np.nan
    assert line_support(prob, 30.0, 30.0, 0) == 0.0


def test_the_reported_confidence_is_the_networks_probability_along_the_line_not_the_masks_share():
    w = h = 256
    mask = row_mask(w, h, [(0.54 * (w - 1), 0.54 * (w - 1))])
    sure, unsure = triangle_scan(mask), triangle_scan(mask * 0.6)  # the same mask at threshold 0.5
    assert sure.lx2 == unsure.lx2 and sure.lx1 == unsure.lx1
    assert sure.confidence == pytest.approx(1.0) and unsure.confidence == pytest.approx(0.6)
    # a 0/255 mask (a label read as it is) counts as the mask, not as probabilities over 1
    assert triangle_scan((mask * 255).astype(np.uint8)).confidence == pytest.approx(1.0)
