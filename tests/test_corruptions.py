"""The image corruptions of ``croprow robustness``: exact on constructed frames, and their specs."""
import numpy as np
import pytest

from croprow_msgs_py.errors import ConfigError
from croprow_perception.evaluation.corruptions import DEFAULT_SPECS, parse

pytestmark = [pytest.mark.unit]


def _frame(w=512, h=288, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def test_specs_round_trip_and_the_defaults_parse():
    assert parse("white-balance:1.15/1/0.85").spec == "white-balance:1.15/1/0.85"
    assert parse("jpeg:15").params == (15.0,)
    assert [parse(s).spec for s in DEFAULT_SPECS] == list(DEFAULT_SPECS)


@pytest.mark.parametrize("spec,message", [
    ("blur:3", "unknown corruption 'blur'"), ("jpeg:x", "must be numbers"), ("white-balance:1/1", "takes 3"),
    ("noise:-1", ">= 0"), ("jpeg:0", "JPEG quality must be 1..100"), ("resolution:0.5", "factor must be >= 1"),
    ("fog", "must be numbers"), ("exposure:nan", ">= 0"),
])
def test_a_bad_spec_says_what_is_wrong(spec, message):
    with pytest.raises(ConfigError, match=message):
        parse(spec)


def test_colour_corruptions_are_exact():
    img = _frame()
    grey = parse("saturation:0")(img)
    assert (grey[..., 0] == grey[..., 1]).all() and (grey[..., 1] == grey[..., 2]).all()
    assert np.abs(grey[..., 0].astype(float) - img.mean(axis=2)).max() <= 1.0
    assert np.abs(parse("saturation:1")(img).astype(int) - img).max() <= 1  # float round trip
    warm = parse("white-balance:1/0.5/0")(img)
    assert (warm[..., 0] == img[..., 0]).all() and (warm[..., 2] == 0).all()
    assert np.abs(warm[..., 1].astype(float) - img[..., 1] * 0.5).max() <= 1.0
    assert (parse("exposure:2")(img) == np.clip(img.astype(int) * 2, 0, 255)).all()
    assert (parse("fog:1")(img) == 200).all()


def test_motion_blur_spreads_a_vertical_line_sideways_by_its_length_at_512_px():
    for w, spread in ((512, 9), (1024, 18)):
        img = np.zeros((64, w, 3), np.uint8)
        img[:, w // 2] = 180
        out = parse("motion-blur:9")(img)
        cols = np.nonzero(out[32, :, 0])[0]
        assert cols.size == spread
        assert int(out[32, :, 0].sum()) == pytest.approx(180, abs=spread)  # the line's light kept
        assert (out[:, :, 0] == out[32:33, :, 0]).all()  # nothing moves up or down


def test_the_others_keep_the_frame_and_repeat_exactly():
    img = _frame()
    for spec in ("defocus:3", "jpeg:30", "noise:20", "resolution:4"):
        a, b = parse(spec)(img), parse(spec)(img)
        assert a.shape == img.shape and a.dtype == np.uint8 and (a == b).all(), spec
        assert abs(float(a.mean()) - float(img.mean())) < 3, spec
    assert (parse("resolution:1")(img) == img).all()


def test_a_frame_without_colour_is_told_from_a_dull_field(fixtures):
    """The perception node's and bag detect's check (detector.colourless): grey and mono frames, JPEG
    compressed too, are colourless; the least colourful field frame at hand and a desaturated one are not."""
    import cv2

    from croprow_perception.detector import colourless

    frames = [cv2.imread(str(p))[..., ::-1] for p in sorted((fixtures / "field" / "image").glob("*.jpg"))]
    assert not any(colourless(f) for f in frames)
    assert not any(colourless(parse("saturation:0.4")(f)) for f in frames)
    assert all(colourless(parse("saturation:0")(f)) for f in frames)
    assert all(colourless(parse("jpeg:30")(parse("saturation:0")(f))) for f in frames)
