"""``network.flip_average``: the network run on the frame and on its mirror image, the maps averaged."""
import numpy as np
import pytest

from croprow_perception.colour import ColourParams
from croprow_perception.detector import CropRowDetector, NetworkParams
from croprow_perception.synthetic import field_image


@pytest.fixture(scope="module")
def detector():
    # the colour checks off: they look at a grid of the input that is not mirror-symmetric (columns 0, 4, …),
    # so a lifted frame and its mirror image may be lifted by slightly different gains
    return CropRowDetector(threads=1, colour=ColourParams(floor=0.0, blue_floor=0.0))


@pytest.fixture(scope="module")
def frame(detector):
    """A field frame at the network's input size (prepared without a resize: its mirror image is exact)."""
    w, h = detector.size
    return np.ascontiguousarray(field_image()[::6, ::5][:h, :w])


def _mirrored(rgb):
    return np.ascontiguousarray(rgb[:, ::-1])


def test_the_flip_average_is_the_mean_of_the_frames_map_and_its_mirrors_map(detector, frame):
    detector.network = NetworkParams()
    plain, mirror = detector.segment(frame), detector.segment(_mirrored(frame))[:, ::-1]
    assert np.abs(plain - mirror).max() > 0.1  # the network alone is not symmetric: there is something to average
    detector.network = NetworkParams(flip_average=True)
    both = detector.segment(frame)
    np.testing.assert_allclose(both, (plain + mirror) / 2, atol=1e-5)  # one batch of two, not two passes
    # and so the map of the mirrored frame is the mirror image of the frame's map
    np.testing.assert_allclose(detector.segment(_mirrored(frame))[:, ::-1], both, atol=1e-6)
    detector.network = NetworkParams()
    np.testing.assert_array_equal(detector.segment(frame), plain)  # off again: the network alone


def test_a_flip_averaged_detection_reports_a_line(detector):
    detector.network = NetworkParams(flip_average=True)
    try:
        det = detector.detect(field_image())
    finally:
        detector.network = NetworkParams()
    assert det.line is not None and abs(det.line.lx2 - field_image().shape[1] / 2) < 0.1 * field_image().shape[1]
