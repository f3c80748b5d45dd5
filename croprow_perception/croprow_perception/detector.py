"""Image → central crop row: resize, U-Net, Triangle Scan; no ROS."""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np
import torch

from croprow_msgs_py.config import setting
from croprow_msgs_py.errors import DataError
from croprow_msgs_py.line import CropRowLine

from .ground import curve_kernels
from .ground.curve import CurveParams, GroundRow, fit_ground_row, image_rows, linspace, row_spacing
from .ground.ground import GroundCamera, MountParams
from .rowline import tsm_kernels
from .rowline.row_end import RowEnd, RowEndParams, find_row_end
from .rowline.tsm import RowLine, TSMParams, row_sums, triangle_scan
from .segmentation import input_kernels
from .segmentation.colour import ColourParams, blue_gains, colour_stats, lift_colour
from .segmentation.model_io import DEFAULT_MODEL, MEAN, STD, load_checkpoint
from .segmentation.thread_choice import ThreadChooser
from .segmentation.unet import InferenceUNet

MIN_SIDE = 16
CURVE_SAMPLES = 12  # points of the ground curve carried in the line message (overlay, viewers)
SPACING_REACH = 3.5  # m: the neighbouring rows are measured this far ahead (farther they merge in the mask)
# the compiled loops, each module beside the algorithm it serves
KERNEL_MODULES = (input_kernels, tsm_kernels, curve_kernels)


def warm_up_kernels() -> None:
    """Compile (or load from numba's cache) every compiled loop for the array types the detector hands
    it, so that no frame waits for it."""
    for module in KERNEL_MODULES:
        module.warm_up()


class BadImageError(DataError):
    """The image cannot be processed (wrong shape, type or size)."""


def check_image(rgb: np.ndarray) -> None:
    """Raise BadImageError unless ``rgb`` is an HxWx3 uint8 array of a usable size."""
    if not isinstance(rgb, np.ndarray):
        raise BadImageError(f"expected a numpy array, got {type(rgb).__name__}")
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise BadImageError(f"expected an HxWx3 RGB image, got shape {rgb.shape}")
    if rgb.dtype != np.uint8:
        raise BadImageError(f"expected uint8 pixels, got {rgb.dtype}")
    if min(rgb.shape[:2]) < MIN_SIDE:
        raise BadImageError(f"image {rgb.shape[1]}x{rgb.shape[0]} is too small (min side {MIN_SIDE} px)")


# grey levels of mean spread between a frame's channels: CRDLD's field frames 4.7–40 (median 10.8), a
# grey one 0 (JPEG-compressed too), at saturation 0.1 from 0.5
COLOURLESS_CHROMA = 1.0
COLOURLESS_SAMPLES = 1024  # pixels looked at, on a regular grid, whatever the frame's size


def colourless(rgb: np.ndarray) -> bool:
    """Whether a frame carries (almost) no colour: a mono camera's stream (``mono8`` is replicated into
    RGB) or a grey image. Why: the network finds the rows by their colour — on CRDLD frames made grey it
    detects under 1 % (``croprow robustness --corruption saturation:0``, docs/results/perception_v2/
    flip_below/robustness.md) — so such a stream stops the robot, and the
    perception node says why instead of reporting no row in silence. On a grid of about a thousand
    pixels, on the node's decoding stage: every 8th pixel of a 1280×720 frame took 2.9 ms (busy machine)."""
    h, w = rgb.shape[:2]
    step = max(1, int(np.sqrt(h * w / COLOURLESS_SAMPLES)))
    s = rgb[::step, ::step].reshape(-1, 3).astype(np.int16)
    return float((s.max(axis=1) - s.min(axis=1)).mean()) < COLOURLESS_CHROMA


def colour_notes(detector: "CropRowDetector", rgb: np.ndarray) -> dict:
    """What a record says about the colour of a frame ``detector`` has just prepared: ``colourless`` for a
    grey one (no row can be found), else ``colour_gain`` when its colour was scaled up and ``blue_gain`` when
    its blue was (``colour.py``), else nothing — for the node's counts, ``croprow detect`` and ``croprow bag
    detect``."""
    return gain_notes(rgb, detector.colour_gain, detector.blue_gain)


def gain_notes(rgb: np.ndarray, colour_gain: float, blue_gain: float) -> dict:
    """``colour_notes`` of a frame prepared with these gains (``Prepared``: frames prepared on several
    threads at once each carry their own)."""
    if colourless(rgb):
        return {"colourless": True}
    notes = {}
    if colour_gain > 1.0:
        notes["colour_gain"] = round(colour_gain, 3)
    if blue_gain > 1.0:
        notes["blue_gain"] = round(blue_gain, 3)
    return notes


def frame_notes(detector: "CropRowDetector", det: "Detection", rgb: np.ndarray) -> dict:
    """A record's notes on how a frame was handled (``croprow detect``, ``croprow bag detect``): its colour
    (``colour_notes``) and ``mirrored`` when its line was found with the mirror pass (``network.flip_*``)."""
    notes = colour_notes(detector, rgb)
    if det.mirrored:
        notes["mirrored"] = True
    return notes


@dataclass
class Detection:
    line: RowLine | None  # in pixels of the image as given; None when no row was found
    prob: np.ndarray  # row probability at the network resolution
    latency_ms: float
    width: int  # size of the image as given
    height: int
    ground: GroundRow | None = None  # the row as a curve on the ground (None: not fitted or not seen)
    curve_px: tuple = ()  # ((u, v), …) samples of that curve in the image's pixels
    row_end: RowEnd | None = None  # where the row's plants end (None: not seen, or it runs on out of sight)
    row_spacing: float | None = None  # m to the neighbouring rows, measured in the mask
    row_end_px: tuple | None = None  # (u, v, half-width px) of the row end in the image's pixels (overlays)
    mirrored: bool = False  # found on the mean of the frame's map and its mirror image's (network.flip_*)

    def to_line(self, stamp_sec: int = 0, stamp_nanosec: int = 0, frame_id: str = "") -> CropRowLine:
        """The one conversion from a detection to the graph's line model (message, records)."""
        ln, g = self.line, self.ground
        if ln is None:
            return CropRowLine(stamp_sec, stamp_nanosec, frame_id, self.width, self.height, False,
                               latency_ms=self.latency_ms)
        curve = {} if g is None else dict(
            row_offset_m=g.offset, row_heading_rad=g.heading, row_curvature=g.curvature,
            curve_confidence=min(1.0, max(0.0, g.confidence)), curve_near_m=g.near, curve_far_m=g.far,
            curve_px=self.curve_px)
        if g is not None:
            curve.update(row_spacing_m=self.row_spacing if self.row_spacing is not None else float("nan"))
        if g is not None and self.row_end is not None:
            curve.update(row_end_m=self.row_end.distance, row_end_confidence=self.row_end.confidence)
        return CropRowLine(stamp_sec, stamp_nanosec, frame_id, self.width, self.height, True, ln.lx1, ln.lx2,
                           ln.confidence, ln.anchor_fallback, self.latency_ms, **curve)


class Prepared(NamedTuple):
    """The network's input for one frame and the gains its colour and its blue were lifted by (1: as it came)."""

    x: torch.Tensor
    colour_gain: float
    blue_gain: float


class RowCurve(NamedTuple):
    """What ``CropRowDetector.row_curve`` finds; ``rows``, ``ground`` and ``camera`` are None without a
    line or with the curve off."""

    mask: np.ndarray  # the thresholded probability map
    sums: tuple | None  # tsm.row_sums of the mask
    line: RowLine | None  # in the mask's pixels
    rows: object = None  # curve.image_rows of the mask
    ground: GroundRow | None = None
    camera: GroundCamera | None = None


@dataclass(frozen=True)
class NetworkParams:
    """How the network is run on a frame (``network.*``)."""

    # the mirrored frame through the network as a second map averaged with the first: on the validation frames
    # neither on every frame nor on the unsure ones alone did it lower the error or the tail, and it costs a
    # second pass (docs/results/tail/decisions.md); kept as an option
    flip_average: bool = setting(False, "also run the network on the mirrored frame and average the two row maps "
                                        "(a more accurate line for 1.6-1.7x the network's time)")
    # a frame with no line keeps none: the mirror sharpens a line, it is not a search
    flip_below: float = setting(0.0, "when flip_average is off: a frame whose line's confidence is below this "
                                     "also goes through the network mirrored, and its line is found on the mean "
                                     "of the two row maps (0 = never)")

    def __post_init__(self) -> None:
        if not 0.0 <= self.flip_below <= 1.0:
            raise ValueError(f"invalid network parameter(s): flip_below={self.flip_below!r} (0 … 1)")


@dataclass(frozen=True)
class DetectorConfig:
    """What a CropRowDetector is made from: the network file and how it runs, and each stage's parameters
    (the perception node's parameter groups: ``tsm.*``, ``curve.*``, ``camera.*``, ``row_end.*``,
    ``colour.*``, ``network.*``)."""

    model_path: str | Path | None = None  # None: the shipped default model
    device: str = "cpu"
    threads: int | None = None  # torch CPU threads (None: torch's default)
    adaptive_threads: bool = False  # one thread instead of ``threads`` while one runs the network faster
    tsm: TSMParams = TSMParams()
    curve: CurveParams = CurveParams()
    mount: MountParams = MountParams()
    row_end: RowEndParams = RowEndParams()
    colour: ColourParams = ColourParams()
    network: NetworkParams = NetworkParams()


class CropRowDetector:
    """Loads the U-Net once and detects the central row in RGB frames; made from one DetectorConfig. The
    stages' parameters (``tsm``, ``curve``, ``mount``, ``row_end``, ``colour``, ``network``) may be replaced
    between frames (the node's live parameter updates)."""

    def __init__(self, config: DetectorConfig = DetectorConfig()) -> None:
        model_path, device, threads = config.model_path, config.device, config.threads
        tsm, curve, mount, row_end = config.tsm, config.curve, config.mount, config.row_end
        adaptive_threads, colour, network = config.adaptive_threads, config.colour, config.network
        if threads:
            torch.set_num_threads(threads)
        model, self.info = load_checkpoint(model_path, device)
        self.model_name = Path(model_path).name if model_path else DEFAULT_MODEL.name
        # folded BatchNorm + channels-last memory: ≈1.6x faster on these CPUs than the plain model; and
        # its layers run as plain calls (unet.InferenceUNet), a few per cent faster again
        self.model = InferenceUNet(model)
        self.device = torch.device(device)
        self.size = model.config.input_shape[::-1]  # (width, height) of the network's input
        self.tsm = tsm
        self.curve = curve
        self.mount = mount
        self.row_end = row_end
        self.colour = colour
        self.network = network
        self.colour_gain = 1.0  # the factor the last prepared frame's colour was scaled by (colour.py)
        self.blue_gain = 1.0  # and its blue
        self.camera: GroundCamera | None = None  # from CameraInfo; else the mount's field of view
        self.thread_chooser: ThreadChooser | None = None  # (made after the warm-up: warm passes only)
        for _ in range(2):  # first inference allocates and tunes kernels: do it before frames arrive
            self.segment(np.zeros((self.size[1], self.size[0], 3), np.uint8))
        # and the compiled loops are compiled or loaded from their cache on first use — seconds in a
        # fresh checkout, a fraction of one later
        warm_up_kernels()
        # ``adaptive_threads``: the network's passes timed, and one thread instead of ``threads`` whenever
        # one runs it faster (thread_choice: a busy machine); CPU only — a GPU's pass does not use them
        if adaptive_threads and self.device.type == "cpu":
            self.thread_chooser = ThreadChooser(threads or torch.get_num_threads())

    def describe(self) -> dict:
        """Which detector made a report: its model file and input, and how frames reach the network."""
        return {"model": self.model_name, "input_size": "{}x{}".format(*self.size),
                "flip_average": self.network.flip_average, "flip_below": self.network.flip_below,
                "colour_floor": self.colour.floor,
                "blue_floor": self.colour.blue_floor}

    def prepare(self, rgb: np.ndarray) -> torch.Tensor:
        """The network's input for one RGB frame of any size (checked, resized, normalised): the part
        of segmenting that a node can do on another thread while the network runs on the last frame; a
        frame paler than the network's training frames has its colour lifted to theirs, one with less blue than
        CRDLD's frames its blue (``colour``); the gains are kept in ``colour_gain`` and ``blue_gain``."""
        p = self.prepare_frame(rgb)
        self.colour_gain, self.blue_gain = p.colour_gain, p.blue_gain
        return p.x

    def prepare_frame(self, rgb: np.ndarray) -> Prepared:
        """``prepare``, its gains returned instead of kept: safe to call on several threads at once."""
        check_image(rgb)
        h, w = rgb.shape[:2]
        nw, nh = self.size
        if h >= nh and w >= nw and (h % nh or w % nw):
            # cv2's INTER_AREA in one compiled pass, the same numbers: 1.5 → 0.9 ms at 640×360 → 192×192
            # (a reduction by a factor that is not an integer is cv2's slow path). The frame made contiguous
            # and writeable, the one array type compiled at start-up: a message's read-only buffer would be
            # another type, compiled (≈ 3 s) on a frame
            pixels = input_kernels.area_resize(np.require(rgb, requirements=("C", "W")), nw, nh)
        else:  # an enlargement, or a reduction by integers (cv2's fast path)
            pixels = cv2.resize(rgb, self.size, interpolation=cv2.INTER_AREA).astype(np.float32)
        view = torch.from_numpy(pixels)[None].permute(0, 3, 1, 2)  # (1, 3, H, W) over the same memory
        stats = colour_stats(view)  # both checks' grid statistics in one compiled pass
        lifted, gain = lift_colour(view, self.colour.floor, stats)
        colour_gain = float(gain[0])  # 1: the frame as it came (the node counts the others)
        if lifted is not view:
            pixels = np.ascontiguousarray(lifted[0].permute(1, 2, 0).numpy())
            stats = colour_stats(lifted)
        gains, gain = blue_gains(lifted, self.colour.blue_floor, stats)
        # the gains, their clipping and the normalisation in one compiled pass (input_kernels.normalise)
        x = input_kernels.normalise(pixels, gains[0].numpy(), MEAN, STD)
        x = torch.from_numpy(x)[None].permute(0, 3, 1, 2)  # channels-last, as the network runs it
        return Prepared(x.to(self.device, memory_format=torch.channels_last), colour_gain, float(gain[0]))

    def infer(self, x: torch.Tensor, mirrored: bool = False) -> np.ndarray:
        """Row probability (the input's height × width, float32) for an input made by ``prepare``; with
        ``mirrored``, the mirrored input's map mirrored back (the network alone, one pass)."""
        return self.infer_batch(x, mirrored)[0]

    @torch.inference_mode()
    def infer_batch(self, x: torch.Tensor, mirrored: bool = False) -> np.ndarray:
        """``infer`` for a batch of inputs (N, 3, H, W; channels-last) in one pass: (N, H, W) maps."""
        chooser = self.thread_chooser
        if chooser is None:
            return self._row_maps(x, mirrored)
        n = chooser.threads()
        # torch's count is each OS thread's own (OpenMP's): set on the thread that runs the network
        if torch.get_num_threads() != n:
            torch.set_num_threads(n)
        t0 = time.perf_counter()
        prob = self._row_maps(x, mirrored)
        chooser.record((time.perf_counter() - t0) * 1000 / len(x))  # a frame's share: batches of any size
        return prob

    def _row_maps(self, x: torch.Tensor, mirrored: bool = False) -> np.ndarray:
        """The network's row probability for each input of ``x`` (N, H, W) — with ``network.flip_average`` the
        mean of its map and of the mirrored input's map mirrored back (one batch of 2N); ``mirrored``: the
        latter alone."""
        if mirrored:
            flipped = x.flip(3).contiguous(memory_format=torch.channels_last)
            return torch.sigmoid(self.model(flipped))[:, 0].flip(2).float().cpu().numpy()
        if not self.network.flip_average:
            return torch.sigmoid(self.model(x))[:, 0].float().cpu().numpy()
        n = len(x)
        both = torch.cat([x, x.flip(3)]).contiguous(memory_format=torch.channels_last)
        prob = torch.sigmoid(self.model(both))[:, 0]
        return ((prob[:n] + prob[n:].flip(2)) * 0.5).float().cpu().numpy()

    def unsure(self, det: Detection) -> bool:
        """Whether ``det``, found on the network's map alone, is unsure enough for the mirror pass
        (``network.flip_below``)."""
        if self.network.flip_average or self.network.flip_below <= 0.0:
            return False
        return det.line is not None and det.line.confidence < self.network.flip_below

    def find(self, x: torch.Tensor, size: tuple[int, int], remembered: np.ndarray | None = None,
             tsm: TSMParams | None = None, mirror: bool | None = None) -> Detection:
        """The row in an input made by ``prepare`` (network, then ``locate``) — a second, mirrored pass
        where the first line is unsure (``network.flip_below``; ``mirror`` True: whatever the line, as
        ``croprow bench perception`` times an unsure frame), the line then found on the two maps' mean."""
        prob = self.infer(x)
        det = self.locate(prob, size, remembered, tsm)
        det.mirrored = self.network.flip_average  # (then the map is the mean already)
        if det.mirrored or not (self.unsure(det) if mirror is None else mirror):
            return det
        det = self.locate((prob + self.infer(x, mirrored=True)) * 0.5, size, remembered, tsm)
        det.mirrored = True
        return det

    def find_batch(self, xs: list[torch.Tensor], sizes: list[tuple[int, int]],
                   tsm: TSMParams | None = None) -> list[Detection]:
        """``find`` for several frames at once (no remembered points): the network on all their inputs as one
        batch, ``locate`` on each map, then the mirror pass for the unsure ones as a second batch. Why: a batch
        costs the network less per frame than single passes (offline detection, ``croprow bag detect``).
        Each Detection's ``latency_ms`` is its ``locate`` and its share of the batches' network time."""
        if not xs:
            return []
        batch = torch.cat(xs).contiguous(memory_format=torch.channels_last)
        t0 = time.perf_counter()
        probs = self.infer_batch(batch)
        share = (time.perf_counter() - t0) * 1000 / len(xs)
        dets = [self.locate(prob, size, None, tsm) for prob, size in zip(probs, sizes)]
        for det in dets:
            det.latency_ms += share
            det.mirrored = self.network.flip_average
        unsure = [i for i, det in enumerate(dets) if not det.mirrored and self.unsure(det)]
        if unsure:
            t0 = time.perf_counter()
            mirrored = self.infer_batch(batch[unsure], mirrored=True)
            share_mirror = (time.perf_counter() - t0) * 1000 / len(unsure)
            for i, other in zip(unsure, mirrored):
                det = self.locate((probs[i] + other) * 0.5, sizes[i], None, tsm)
                det.latency_ms += dets[i].latency_ms + share_mirror
                det.mirrored = True
                dets[i] = det
        return dets

    def segment(self, rgb: np.ndarray) -> np.ndarray:
        """Row probability (the input's height × width, float32) for one RGB frame of any size."""
        return self.infer(self.prepare(rgb))

    def camera_for(self, width: int, height: int) -> GroundCamera:
        """The ground camera of a ``width`` × ``height`` frame (CameraInfo scaled to it, or the fov)."""
        cam = self.camera
        if cam is None or cam.mount != self.mount:
            return GroundCamera.from_fov(width, height, self.mount)
        return cam if (cam.width, cam.height) == (width, height) else cam.scaled(width, height)

    def detect(self, rgb: np.ndarray, remembered: np.ndarray | None = None, tsm: TSMParams | None = None,
               size: tuple[int, int] | None = None) -> Detection:
        """Segment, run TSM (and the ground curve, with ``remembered`` row points of earlier frames in
        this frame's base_link; ``tsm`` overrides the detector's Triangle Scan parameters for this frame)
        and return the line in the pixels of the camera frame: ``size`` (width, height) when ``rgb`` was
        decoded at a reduced scale, else ``rgb``'s own."""
        t0 = time.perf_counter()
        det = self.find(self.prepare(rgb), size or (rgb.shape[1], rgb.shape[0]), remembered, tsm)
        det.latency_ms = (time.perf_counter() - t0) * 1000
        return det

    def row_curve(self, prob: np.ndarray, size: tuple[int, int], remembered: np.ndarray | None = None,
                  tsm: TSMParams | None = None) -> RowCurve:
        """The first part of ``locate``: the Triangle Scan's line (refined) and the ground curve — what
        steering needs (issue #13 times it apart)."""
        tsm = tsm or self.tsm
        mask = prob > tsm.mask_threshold
        # one set of per-row sums of the mask for the refinement, the curve fit, the row end and the
        # spacing (each made its own before)
        sums = row_sums(mask) if tsm.refine or self.curve.enabled else None
        line = triangle_scan(prob, tsm, sums)
        if line is None or not self.curve.enabled:
            return RowCurve(mask, sums, line)
        cam = self.camera_for(*size)
        rows = image_rows(mask, cam, max(self.curve.max_range_m, self.row_end.max_range_m, SPACING_REACH), sums)
        ground = fit_ground_row(prob, line.lx1, line.lx2, cam, self.curve, tsm.mask_threshold, remembered, rows)
        return RowCurve(mask, sums, line, rows, ground, cam)

    def locate(self, prob: np.ndarray, size: tuple[int, int], remembered: np.ndarray | None = None,
               tsm: TSMParams | None = None) -> Detection:
        """Everything after the network: the row in the probability map ``prob`` of a camera frame of
        ``size`` (width, height) — Triangle Scan, ground curve, row end, spacing."""
        t0 = time.perf_counter()
        mask, _, line, rows, ground, cam = self.row_curve(prob, size, remembered, tsm)
        w, h = size
        curve_px, end, spacing, end_px = (), None, None, None
        if ground is not None:  # then so are rows and cam
            xs = linspace(ground.near, ground.far, CURVE_SAMPLES)
            u, v = cam.ground_to_pixel(xs, ground.y_at(xs))
            seen = np.isfinite(u) & np.isfinite(v)  # NaN behind the camera
            curve_px = tuple(zip(u[seen].tolist(), v[seen].tolist()))
            end = find_row_end(mask, cam, ground, self.row_end, rows) if self.row_end.enabled else None
            spacing = row_spacing(mask, cam, ground, SPACING_REACH, rows=rows)
            end_px = _end_in_pixels(cam, end)
        if line is not None:
            line = line.scaled(w, h)
        return Detection(line, prob, (time.perf_counter() - t0) * 1000, w, h, ground, curve_px, end, spacing, end_px)


def _end_in_pixels(cam: GroundCamera, end: RowEnd | None) -> tuple | None:
    """(u, v, half-width px) of the row end in the camera's pixels, for overlays."""
    if end is None:
        return None
    u, v = cam.ground_to_pixel([end.distance, end.distance], [end.lateral, end.lateral + 0.25])
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(v))):
        return None
    return float(u[0]), float(v[0]), float(abs(u[1] - u[0]))
