"""``network.flip_average`` and ``network.flip_below``: the network run on the frame and on its mirror image,
the maps averaged (on every frame, or where the line is unsure)."""
import numpy as np
import pytest

from croprow_perception.detector import CropRowDetector, DetectorConfig, NetworkParams
from croprow_perception.evaluation.synthetic import field_image
from croprow_perception.segmentation.colour import ColourParams

pytestmark = [pytest.mark.unit]


@pytest.fixture(scope="module")
def detector():
    # the colour checks off: they look at a grid of the input that is not mirror-symmetric (columns 0, 4, …),
    # so a lifted frame and its mirror image may be lifted by slightly different gains
    return CropRowDetector(DetectorConfig(threads=1, colour=ColourParams(floor=0.0, blue_floor=0.0)))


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


def _with(detector, network: NetworkParams, fn):
    detector.network = network
    try:
        return fn()
    finally:
        detector.network = NetworkParams()


def test_the_mirror_pass_runs_where_the_line_is_under_flip_below(detector, frame):
    """``network.flip_below``: a frame whose line's confidence is under it is found on the mean of its map and
    its mirror image's; one at or over it on its own map — the threshold decides, nothing else."""
    size = (frame.shape[1], frame.shape[0])
    plain = _with(detector, NetworkParams(flip_below=0.0), lambda: detector.detect(frame))
    assert not plain.mirrored and plain.line is not None
    mirror = detector.segment(_mirrored(frame))[:, ::-1]
    conf = plain.line.confidence
    sure = _with(detector, NetworkParams(flip_below=conf * 0.999), lambda: detector.detect(frame))
    assert not sure.mirrored and sure.line == plain.line
    np.testing.assert_array_equal(sure.prob, plain.prob)
    unsure = _with(detector, NetworkParams(flip_below=min(1.0, conf * 1.001)), lambda: detector.detect(frame))
    assert unsure.mirrored
    np.testing.assert_allclose(unsure.prob, (plain.prob + mirror) / 2, atol=1e-6)
    # the line of the averaged map: as ``locate`` finds it on that map
    assert unsure.line == detector.locate(unsure.prob, size).line != plain.line
    # flip_average runs every frame through both already: no third pass
    both = _with(detector, NetworkParams(flip_average=True, flip_below=1.0), lambda: detector.detect(frame))
    assert both.mirrored
    np.testing.assert_allclose(both.prob, unsure.prob, atol=1e-5)


def test_a_frame_without_a_line_keeps_one_pass(detector):
    w, h = detector.size
    soil = np.full((h, w, 3), (120, 90, 60), np.uint8)  # bare soil: no row
    det = _with(detector, NetworkParams(flip_below=1.0), lambda: detector.detect(soil))
    assert det.line is None and not det.mirrored


@pytest.mark.parametrize("value", [-0.1, 1.01])
def test_flip_below_is_a_confidence(value):
    with pytest.raises(ValueError, match="flip_below"):
        NetworkParams(flip_below=value)
