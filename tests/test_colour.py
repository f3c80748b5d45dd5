"""The colour lift (croprow_perception/segmentation/colour.py): exact on constructed frames, then in the detector."""
import numpy as np
import pytest
import torch

from croprow_perception.segmentation.colour import (
    BLUE_FLOOR,
    CHROMA_STEP,
    COLOUR_FLOOR,
    MAX_LIFT,
    ColourParams,
    blue_gains,
    lift_colour,
    relative_chroma,
)

pytestmark = [pytest.mark.unit]


def _frame(chroma: float, seed: int = 0, h: int = 112, w: int = 256) -> np.ndarray:
    """A frame of mid greys (no clipping when lifted) whose colour is scaled to ``chroma``."""
    rng = np.random.default_rng(seed)
    grey = rng.uniform(90, 160, (h, w, 1))
    colour = rng.normal(0, 20, (h, w, 3))
    colour -= colour.mean(axis=2, keepdims=True)  # a pure colour: it leaves each pixel's grey as it is
    rgb = grey + colour
    return grey + colour * chroma / _chroma_of_pixels(rgb)


def _x(rgb: np.ndarray) -> torch.Tensor:
    """Float pixel values as the detector holds them before the network's normalisation: (1, 3, H, W) over an
    (H, W, 3) array's memory (channels-last)."""
    return torch.from_numpy(rgb.astype(np.float32))[None].permute(0, 3, 1, 2)


def _chroma(x: torch.Tensor) -> np.ndarray:
    return relative_chroma(x).numpy()


def _pixels(x: torch.Tensor) -> torch.Tensor:
    """The pixel values (0–255) of the network's normalised input ``x``."""
    from croprow_perception.segmentation.model_io import MEAN_T, STD_T

    return x * STD_T + MEAN_T


def _chroma_of_pixels(rgb: np.ndarray) -> float:
    return float(relative_chroma(torch.from_numpy(rgb).permute(2, 0, 1)[None].float())[0])


def test_a_frame_as_colourful_as_the_training_frames_is_passed_on_untouched():
    x = _x(_frame(1.5 * COLOUR_FLOOR))
    assert lift_colour(x)[0] is x
    assert lift_colour(x, 0.0)[0] is x  # and the lift off passes everything
    pale = _x(_frame(0.5 * COLOUR_FLOOR))
    assert lift_colour(pale, 0.0)[0] is pale


def test_a_pale_frame_is_lifted_to_the_floor_its_grey_and_cast_kept():
    rgb = _frame(0.5 * COLOUR_FLOOR) + np.array([8.0, 0.0, -8.0])  # and a warm cast
    x = _x(rgb)
    out, gain = lift_colour(x)
    assert gain.tolist() == pytest.approx([2.0], rel=1e-4)
    assert out.shape == x.shape
    assert _chroma(out)[0] == pytest.approx(COLOUR_FLOOR, rel=1e-4)
    px_in, px_out = x, out
    assert torch.allclose(px_out.mean(1), px_in.mean(1), atol=1e-3)  # each pixel's grey kept
    # the frame's mean colour kept (the colour is scaled about the mean of relative_chroma's grid)
    assert torch.allclose(px_out.mean((2, 3)), px_in.mean((2, 3)), atol=0.05)
    centre = px_in[:, :, ::CHROMA_STEP, ::CHROMA_STEP].mean((2, 3), keepdim=True)

    def own(px):  # each pixel's colour about that centre, its grey taken out
        dev = px - centre
        return dev - dev.mean(1, keepdim=True)

    assert torch.allclose(own(px_out), 2 * own(px_in), atol=1e-3)  # doubled: 0.5 × the floor lifted to it


def test_the_lift_is_capped_and_a_grey_frame_stays_grey():
    x = _x(_frame(0.1 * COLOUR_FLOOR))
    assert _chroma(lift_colour(x)[0])[0] == pytest.approx(MAX_LIFT * 0.1 * COLOUR_FLOOR, rel=1e-4)
    grey = _x(np.repeat(np.random.default_rng(1).uniform(0, 255, (112, 256, 1)), 3, axis=2))
    out = lift_colour(grey)[0]
    assert torch.isfinite(out).all() and torch.allclose(out, grey, atol=1e-3)
    black = _x(np.zeros((112, 256, 3)))
    assert torch.allclose(lift_colour(black)[0], black, atol=1e-5)


def test_each_image_of_a_batch_is_lifted_by_its_own_colour():
    pale, rich = _x(_frame(0.5 * COLOUR_FLOOR, seed=2)), _x(_frame(2 * COLOUR_FLOOR, seed=3))
    out, gain = lift_colour(torch.cat([pale, rich]))
    assert gain.tolist() == pytest.approx([2.0, 1.0], rel=1e-4)
    assert _chroma(out) == pytest.approx([COLOUR_FLOOR, 2 * COLOUR_FLOOR], rel=1e-4)
    assert torch.allclose(out[1], rich[0], atol=1e-5)


def test_the_chroma_does_not_see_exposure_or_an_added_cast():
    rgb = _frame(0.03)
    assert _chroma_of_pixels(rgb * 0.5) == pytest.approx(_chroma_of_pixels(rgb))
    # a pure colour offset leaves the grey levels, and so the chroma, as they were
    assert _chroma_of_pixels(rgb + np.array([12.0, -6.0, -6.0])) == pytest.approx(_chroma_of_pixels(rgb), rel=1e-6)


def test_the_detector_lifts_pale_frames_only(fixtures):
    import cv2

    from croprow_perception.detector import CropRowDetector, DetectorConfig
    from croprow_perception.evaluation.corruptions import parse

    rgb = cv2.cvtColor(cv2.imread(str(sorted((fixtures / "field" / "image").glob("*.jpg"))[0])), cv2.COLOR_BGR2RGB)
    on = CropRowDetector(DetectorConfig(threads=1))
    off = CropRowDetector(DetectorConfig(threads=1, colour=ColourParams(floor=0.0)))
    assert torch.equal(on.prepare(rgb), off.prepare(rgb))  # a frame with its colour: bit for bit the same input
    assert on.colour_gain == 1.0
    pale = parse("saturation:0.1")(rgb)
    assert _chroma(_pixels(off.prepare(pale)))[0] < COLOUR_FLOOR
    assert _chroma(_pixels(on.prepare(pale)))[0] == pytest.approx(COLOUR_FLOOR, rel=0.02)  # uint8 clipping aside
    assert 1.0 < on.colour_gain <= MAX_LIFT and off.colour_gain == 1.0
    with pytest.raises(ValueError, match="floor"):
        ColourParams(floor=-1.0)


def test_detect_records_say_what_the_colour_of_a_frame_was(tmp_path, fixtures):
    import cv2

    from croprow_perception.commands import detect_files
    from croprow_perception.detector import CropRowDetector, DetectorConfig
    from croprow_perception.evaluation.corruptions import parse

    bgr = cv2.resize(cv2.imread(str(sorted((fixtures / "field" / "image").glob("*.jpg"))[0])), (640, 360))
    paths = [tmp_path / f"{name}.png" for name in ("as_is", "pale", "grey")]
    cv2.imwrite(str(paths[0]), bgr)
    cv2.imwrite(str(paths[1]), parse("saturation:0.1")(bgr))
    cv2.imwrite(str(paths[2]), parse("saturation:0")(bgr))
    as_is, pale, grey = detect_files(CropRowDetector(DetectorConfig(threads=1)), paths, progress=False)
    assert "colour_gain" not in as_is and "colourless" not in as_is
    assert 1.0 < pale["colour_gain"] <= MAX_LIFT and "colourless" not in pale
    assert grey["colourless"] is True and "colour_gain" not in grey


def _grid_ratio(x: torch.Tensor, a: int, b: int) -> float:
    m = x[:, :, ::CHROMA_STEP, ::CHROMA_STEP].mean((2, 3))[0]
    return float(m[a] / m[b])


def lift_blue(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The lifted pixels as ``input_kernels.normalise`` makes them of ``blue_gains`` (before its normalisation)."""
    gains, gain = blue_gains(x)
    return (x * gains.view(-1, 3, 1, 1)).clamp(0.0, 255.0), gain


def _yellow(blue: float) -> torch.Tensor:
    """A frame with colour whose blue channel is scaled by ``blue`` (a yellow cast when < 1)."""
    rgb = _frame(3 * COLOUR_FLOOR)
    rgb[..., 2] *= blue
    return _x(rgb)


def test_a_frame_with_blue_as_crdlds_is_passed_on_untouched_and_a_yellow_one_gets_its_blue_back():
    x = _yellow(1.0)
    assert _grid_ratio(x, 2, 1) > BLUE_FLOOR and blue_gains(x)[0].tolist() == [[1.0, 1.0, 1.0]]
    yellow = _yellow(0.6)
    assert blue_gains(yellow, 0.0)[0].tolist() == [[1.0, 1.0, 1.0]]  # off
    assert blue_gains(torch.cat([x, yellow]))[0][0].tolist() == [1.0, 1.0, 1.0]  # each image by its own colour
    out, gain = lift_blue(yellow)
    assert 1.0 < float(gain[0]) <= MAX_LIFT
    assert _grid_ratio(out, 2, 1) == pytest.approx(BLUE_FLOOR, rel=1e-4)  # blue / green reaches the floor
    assert _grid_ratio(out, 0, 1) == pytest.approx(_grid_ratio(yellow, 0, 1), rel=1e-4)  # red / green kept
    # the three gains' mean is 1: green (and red) × 3 / (2 + gain), blue × 3·gain / (2 + gain)
    green = lambda t: float(t[0, 1].mean())  # noqa: E731
    assert green(out) / green(yellow) == pytest.approx(3 / (2 + float(gain[0])), rel=1e-4)


def test_a_frame_without_blue_is_capped_and_stays_finite():
    out, gain = lift_blue(_yellow(0.0))
    assert float(gain[0]) == MAX_LIFT and torch.isfinite(out).all()
    with pytest.raises(ValueError, match="blue_floor"):
        ColourParams(blue_floor=-0.1)
    with pytest.raises(ValueError, match="blue_floor"):
        ColourParams(blue_floor=1.5)


def test_the_detector_notes_a_frame_whose_blue_it_raised(fixtures):
    import cv2

    from croprow_perception.detector import CropRowDetector, DetectorConfig, colour_notes
    from croprow_perception.evaluation.corruptions import parse

    rgb = cv2.cvtColor(cv2.imread(str(sorted((fixtures / "field" / "image").glob("*.jpg"))[0])), cv2.COLOR_BGR2RGB)
    det = CropRowDetector(DetectorConfig(threads=1))
    off = CropRowDetector(DetectorConfig(threads=1, colour=ColourParams(blue_floor=0.0)))
    assert det.colour.blue_floor == BLUE_FLOOR  # on by default
    sunset = parse("white-balance:1.4/1/0.6")(rgb)
    assert not torch.equal(det.prepare(sunset), off.prepare(sunset))
    assert off.blue_gain == 1.0 and "blue_gain" not in colour_notes(off, sunset)  # 0: off
    det.prepare(sunset)
    notes = colour_notes(det, sunset)
    assert 1.0 < notes["blue_gain"] <= MAX_LIFT and "colour_gain" not in notes
