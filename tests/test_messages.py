"""Message contract: image conversions (with bad input) and the crop-row line encoding."""
import math

import cv2
import numpy as np
import pytest
from sensor_msgs.msg import CompressedImage, Image

from croprow_msgs_py import names
from croprow_msgs_py.image_conv import (
    ImageConversionError,
    compressed_size,
    compressed_to_rgb,
    compressed_to_rgb_scaled,
    image_to_numpy,
    image_to_rgb,
    numpy_to_image,
    rgb_to_compressed,
)
from croprow_msgs_py.line import CropRowLine
from croprow_msgs_py.line_msg import LineMessageError, line_from_msg, line_to_msg

pytestmark = [pytest.mark.unit]


@pytest.fixture
def rgb():
    return np.random.default_rng(0).integers(0, 255, (9, 13, 3), dtype=np.uint8)


def test_rgb_bgr_mono_round_trips(rgb):
    assert np.array_equal(image_to_rgb(numpy_to_image(rgb, "rgb8")), rgb)
    assert np.array_equal(image_to_rgb(numpy_to_image(np.ascontiguousarray(rgb[..., ::-1]), "bgr8")), rgb)
    grey = rgb[..., 0].copy()
    out = image_to_rgb(numpy_to_image(grey, "mono8"))
    assert out.shape == (9, 13, 3) and np.array_equal(out[..., 1], grey)


def test_padded_step_is_honoured(rgb):
    msg = numpy_to_image(rgb, "rgb8")
    padded = np.zeros((9, 13 * 3 + 5), np.uint8)
    padded[:, :39] = rgb.reshape(9, 39)
    msg.step = 44
    msg.data = padded.tobytes()
    assert np.array_equal(image_to_rgb(msg), rgb)


def test_depth_16uc1_both_endians():
    depth = np.arange(6 * 4, dtype=np.uint16).reshape(6, 4) * 1000
    little = numpy_to_image(depth, "16UC1")
    assert np.array_equal(image_to_numpy(little), depth)
    big = Image(height=6, width=4, encoding="16UC1", is_bigendian=1, step=8)
    big.data = depth.astype(">u2").tobytes()
    out = image_to_numpy(big)
    assert out.dtype.isnative and np.array_equal(out, depth)


@pytest.mark.parametrize("mutate,match", [
    (lambda m: setattr(m, "encoding", "yuv422_yuy2"), "unsupported image encoding"),
    (lambda m: setattr(m, "data", bytes(10)), "data length 10"),
    (lambda m: setattr(m, "step", 3), "step 3 is smaller"),
    (lambda m: (setattr(m, "height", 0), setattr(m, "data", b"")), "empty image"),
])
def test_bad_images_raise_clear_errors(rgb, mutate, match):
    msg = numpy_to_image(rgb, "rgb8")
    mutate(msg)
    with pytest.raises(ImageConversionError, match=match):
        image_to_rgb(msg)


def test_depth_is_not_a_colour_image():
    with pytest.raises(ImageConversionError, match="not a colour image"):
        image_to_rgb(numpy_to_image(np.zeros((4, 4), np.uint16), "16UC1"))


def test_numpy_to_image_checks_shape():
    with pytest.raises(ImageConversionError, match="does not fit"):
        numpy_to_image(np.zeros((4, 4), np.uint8), "rgb8")


@pytest.mark.parametrize("fmt", ["jpeg", "png"])
def test_compressed_round_trip(rgb, fmt):
    big = cv2.resize(rgb, (64, 48), interpolation=cv2.INTER_NEAREST)
    out = compressed_to_rgb(rgb_to_compressed(big, fmt))
    assert out.shape == big.shape
    assert np.abs(out.astype(int) - big).mean() < (30 if fmt == "jpeg" else 0.01)


@pytest.mark.parametrize("fmt", ["jpeg", "png"])
@pytest.mark.parametrize("size", [(1280, 720), (641, 359)])
def test_compressed_size_reads_the_header_and_reduced_decoding_keeps_the_sides_above_min(rgb, fmt, size):
    img = cv2.resize(rgb, size, interpolation=cv2.INTER_LINEAR)
    msg = rgb_to_compressed(img, fmt)
    assert compressed_size(bytes(msg.data)) == size
    out, camera = compressed_to_rgb_scaled(msg, (256, 256))
    wide, _ = compressed_to_rgb_scaled(msg, (224, 160))  # a non-square network input
    low, _ = compressed_to_rgb_scaled(msg, (256, 112))  # croprow_unet_256x112.pt's input
    assert camera == size
    if fmt == "jpeg" and size == (1280, 720):
        assert out.shape == (360, 640, 3)  # 1/2: 1/4 would be 180 px high, below the network's 256
        assert wide.shape == low.shape == (180, 320, 3)  # 1/4: 320x180 still holds 224x160 and 256x112
    elif fmt == "jpeg":
        assert out.shape == (359, 641, 3)  # 1/2 would be below 256 px
        assert wide.shape == low.shape == (180, 321, 3)  # 1/2 (odd sides round up); 1/4 would be 90 px high
    else:
        assert out.shape == wide.shape == (size[1], size[0], 3)  # PNG: always whole
    assert compressed_size(b"not an image at all") is None


def test_image_transport_naming_of_the_compressed_stream():
    assert names.transport_topic("/camera/camera/color/image_raw", True) == names.CAMERA_COMPRESSED
    assert names.transport_topic(names.CAMERA_COMPRESSED, True) == names.CAMERA_COMPRESSED
    assert names.transport_topic("/cam/image/", False) == "/cam/image/"


@pytest.mark.parametrize("msg,match", [
    (CompressedImage(format="jpeg", data=b""), "empty compressed"),
    (CompressedImage(format="jpeg", data=b"definitely not a jpeg"), "could not be decoded"),
    (CompressedImage(format="theora", data=b"xx"), "unsupported compressed format"),
])
def test_bad_compressed_images(msg, match):
    with pytest.raises(ImageConversionError, match=match):
        compressed_to_rgb(msg)


def test_line_round_trip_is_lossless():
    line = CropRowLine(12, 345, "cam", 640, 360, True, 301.25, 355.5, 0.875, True, 21.5)
    back = line_from_msg(line_to_msg(line))
    assert back == line
    assert back.theta_deg == pytest.approx(math.degrees(math.atan((355.5 - 301.25) / 360)))
    assert back.offset == pytest.approx((319.5 - 355.5) / 640)  # row right of centre: < 0


def test_no_row_found_encoding():
    none = CropRowLine(1, 2, "cam", 640, 360, False, latency_ms=5.0)
    back = line_from_msg(line_to_msg(none))
    assert not back.found and math.isnan(back.lx1) and back.latency_ms == pytest.approx(5.0)
    assert back.record()["lx1"] is None and back.record()["offset"] is None


def test_malformed_line_messages_are_rejected():
    msg = line_to_msg(CropRowLine(1, 2, "cam", 640, 360, True, 1.0, 2.0))
    msg.polygon.points = msg.polygon.points[:2]
    with pytest.raises(LineMessageError, match="needs 3 points"):
        line_from_msg(msg)
    msg = line_to_msg(CropRowLine(1, 2, "cam", 640, 360, True, 1.0, 2.0))
    msg.polygon.points[2].x = 0.0
    with pytest.raises(LineMessageError, match="image size"):
        line_from_msg(msg)
    msg = line_to_msg(CropRowLine(1, 2, "cam", 640, 360, True, math.nan, 2.0))
    with pytest.raises(LineMessageError, match="one usable end point"):
        line_from_msg(msg)


def test_sim_stamps_stay_monotonic_across_whole_seconds():
    """Accumulated 1/30 s steps land just below whole seconds; the stamp must not fall back 1 s."""
    from croprow_msgs_py.stamps import to_time

    t, previous = 0.0, -1.0
    for _ in range(3000):
        t += 1 / 30
        stamp = to_time(t)
        assert 0 <= stamp.nanosec < 1_000_000_000
        value = stamp.sec + stamp.nanosec * 1e-9
        assert abs(value - t) < 1e-6 and value > previous
        previous = value
    assert (to_time(9.9999999999996).sec, to_time(9.9999999999996).nanosec) == (10, 0)
    with pytest.raises(ValueError):
        to_time(-0.5)


@pytest.mark.parametrize("kwargs,problem", [
    ({"lx1": math.nan}, "not finite"),
    ({"lx2": math.inf}, "not finite"),
    ({"confidence": math.inf}, "outside 0..1"),
    ({"confidence": -0.5}, "outside 0..1"),
    ({"lx1": 1e30}, "far outside"),
    ({"lx2": 5000.0}, "far outside"),  # on a 640 px frame
    ({"width": 0}, "image size"),
    ({"height": 10 ** 6}, "image size"),
    ({"latency_ms": math.nan}, "latency"),
])
def test_implausible_lines_say_why(kwargs, problem):
    good = dict(stamp_sec=1, stamp_nanosec=0, frame_id="cam", width=640, height=360, found=True, lx1=300.0,
                lx2=340.0, confidence=0.8)
    assert CropRowLine(**good).problem() is None
    assert CropRowLine(**{**good, "lx2": -500.0}).problem() is None  # a steep row may end outside the frame
    assert problem in CropRowLine(**{**good, **kwargs}).problem()


def test_one_record_format_and_sign_convention():
    from croprow_msgs_py.line import RECORD_FIELDS

    left = CropRowLine(3, 4, "cam", 640, 360, True, 250.0, 300.0, 0.9)  # bottom left of centre, far end further left
    rec = left.record()
    assert tuple(rec) == RECORD_FIELDS
    assert rec["stamp"] == "3.000000004" and rec["offset"] > 0 and rec["theta_deg"] > 0  # both say: turn left
    right = CropRowLine(0, 0, "", 640, 360, True, 390.0, 340.0, 0.9).record()
    assert right["stamp"] is None and right["offset"] < 0 and right["theta_deg"] < 0


def test_line_with_a_ground_curve_round_trips_and_old_readers_keep_their_points():
    line = CropRowLine(12, 345, "cam", 640, 360, True, 301.25, 355.5, 0.875, False, 21.5, row_offset_m=-0.0625,
                       row_heading_rad=0.03125, row_curvature=0.015625, curve_confidence=0.75, curve_near_m=1.25,
                       curve_far_m=7.0, curve_px=((330.0, 359.0), (325.5, 200.25)), row_end_m=4.5,
                       row_end_confidence=0.5, row_spacing_m=0.625)
    msg = line_to_msg(line)
    assert len(msg.polygon.points) == 8 and msg.polygon.points[1].x == 355.5  # points 0–2 as before
    back = line_from_msg(msg)
    assert back == line and back.has_curve and back.problem() is None
    rec = back.record()
    assert rec["row_offset_m"] == -0.0625 and rec["row_heading_deg"] == pytest.approx(math.degrees(0.03125), abs=1e-3)
    assert (rec["row_end_m"], rec["row_end_confidence"], rec["row_spacing_m"]) == (4.5, 0.5, 0.625)
    bad = line_to_msg(CropRowLine(1, 2, "cam", 640, 360, True, 300.0, 320.0, 0.9, row_offset_m=50.0,
                                  row_heading_rad=0.0, row_curvature=0.0, curve_confidence=0.9))
    assert "implausible" in line_from_msg(bad).problem()


def test_a_row_that_runs_on_out_of_sight_has_no_end_and_old_five_point_curves_still_decode():
    line = CropRowLine(1, 2, "cam", 640, 360, True, 300.0, 320.0, 0.9, row_offset_m=0.0, row_heading_rad=0.0,
                       row_curvature=0.0, curve_confidence=0.9, curve_near_m=1.2, curve_far_m=6.0)
    back = line_from_msg(line_to_msg(line))
    assert not back.has_row_end and back.problem() is None
    assert (back.record()["row_end_m"], back.record()["row_spacing_m"]) == (None, None)
    old = line_to_msg(line)
    old.polygon.points = old.polygon.points[:5]  # a curve as written before row ends existed
    assert line_from_msg(old).has_curve and not line_from_msg(old).has_row_end
    for end, conf, spacing in ((-1.0, 0.5, 0.6), (math.inf, 0.5, 0.6), (4.0, 1.5, 0.6), (4.0, 0.5, -0.6)):
        bad = line_to_msg(CropRowLine(1, 2, "cam", 640, 360, True, 300.0, 320.0, 0.9, row_offset_m=0.0,
                                      row_heading_rad=0.0, row_curvature=0.0, curve_confidence=0.9, row_end_m=end,
                                      row_end_confidence=conf, row_spacing_m=spacing))
        assert "implausible" in line_from_msg(bad).problem(), (end, conf, spacing)
