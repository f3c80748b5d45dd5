"""A frame with less colour than any the network was trained on, lifted to the least colourful of them
before the network sees it; no ROS.

Why: the network finds the rows by their colour, and a frame with less colour than any it learned from
(dusk, a washed-out or badly set camera; the CRDLD test frames at saturation 0.2) is a kind of frame it
does not know; scaled up to the palest training frame's colour it is one it knows. ``croprow robustness
--data DATA`` (docs/results/perception_v2/flip_below/robustness.md) scores the default under that fault;
``--colour-floor 0`` turns the lift off to compare. A frame with that much colour or more is passed on
untouched (the same tensor), so every frame like the training frames is detected as without the lift.
The same for a frame's blue under a yellow cast (``blue_gains``, ``blue_floor``, on by default). Both work
on pixel values (0–255), before the network's normalisation.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from croprow_msgs_py.config import setting

from . import input_kernels

# the first percentile of ``relative_chroma`` over the training frames (CRDLD v1 train, 750, and the sim
# frames of models/README's step 2, 600) as the detector prepares them for the default network: the
# colour of the palest frames the shipped networks learned from (``python docs/results/perception_v2/
# colour_floor/colour_floor.py`` → ``colour_floor.txt``; CRDLD train alone 0.0163, the test split's 0.0155)
COLOUR_FLOOR = 0.0156
# a frame's colour is scaled by at most this (the one value tried); a grey frame has none to scale and
# stays grey (the node reports it: ``detector.colourless``)
MAX_LIFT = 4.0
# relative_chroma looks at every 4th pixel each way (1 792 of a 256×112 input): a frame's colour from a
# sixteenth of its pixels, so the check that runs on every frame costs little on the decoding stage (compiled
# with the blue check in one pass: ``input_kernels.grid_colour``). What the checks and a lift cost a frame:
# ``python docs/results/perception_v2/blue_lift_mission_fix/blue_lift_time.py`` → perception_v2/flip_average/
# bench_perception.md (before and after the fold into one pass)
CHROMA_STEP = 4


# blue over green of a frame's mean colour (on relative_chroma's grid): the first percentile over CRDLD train's 750
# frames as the detector prepares them, ln(B/G) −0.122 (``docs/results/perception_v2/line_confidence/
# cast_correction.py --ratios-only`` → ``cast_ratios.txt``). Under a yellow cast — little blue — the line is
# worse; with their blue raised to this, the CRDLD test frames under a sunset's 1.4 / 1 / 0.6 score
# 1.02° where they score 0.98° (``cast_correction.py --variant blue`` → ``cast_correction_blue.txt``; the lift
# off: ``croprow robustness --data DATA --colour-blue-floor 0``). CRDLD's frames only: the sim's
# own frames carry less blue (median ln(B/G) −0.37), and raised too they score as before (the rendered held-out
# set 6.00° → 5.91°, 372 of 400 frames raised: ``eval_simheld7.md``, ``eval_simheld7_blue.md``)
BLUE_FLOOR = 0.885


@dataclass(frozen=True)
class ColourParams:
    """How perception treats frames with less colour than the network's training frames (``colour.*``)."""

    floor: float = setting(COLOUR_FLOOR, "relative chroma below which a frame's colour is scaled up to it before "
                                         "the network (the palest training frames' colour); 0 = off", 0.0, 1.0)

    # on by default; it raises nearly all the simulator's frames, and the short-field turn
    # (tests/test_field_graph.py) passes with it on or off (mission.PAST_END keeps lines past the row's end out)
    blue_floor: float = setting(BLUE_FLOOR, "blue / green of a frame's mean colour below which its blue is raised "
                                            "to it before the network (0.885: CRDLD's least blue frames); 0 = off",
                                0.0, 1.0)

    def __post_init__(self) -> None:
        bad = [f"{k}={v!r}" for k, v in (("floor", self.floor), ("blue_floor", self.blue_floor)) if not 0.0 <= v <= 1.0]
        if bad:
            raise ValueError(f"invalid colour parameter: {', '.join(bad)} (0 … 1, 0 = off)")


def _own_colour(pixels: torch.Tensor, centre: torch.Tensor) -> torch.Tensor:
    """Each pixel's colour about the colour ``centre`` (N, 3, 1, 1), its grey taken out: (N, 3, H, W)."""
    dev = pixels - centre
    return dev - dev.mean(1, keepdim=True)


def colour_stats(pixels: torch.Tensor) -> torch.Tensor:
    """For each image of an (N, 3, H, W) batch of pixel values (0–255): its mean colour (R, G, B) on the grid of
    every ``CHROMA_STEP``-th pixel each way and its ``relative_chroma`` — (N, 4) float64, one compiled pass an image
    (``input_kernels.grid_colour``; the detector's channels-last input is read where it lies)."""
    return torch.from_numpy(np.stack([input_kernels.grid_colour(np.ascontiguousarray(p.permute(1, 2, 0).numpy()),
                                                          CHROMA_STEP) for p in pixels]))


def relative_chroma(pixels: torch.Tensor) -> torch.Tensor:
    """How colourful each image of an (N, 3, H, W) batch of pixel values (0–255) is, whatever its mean
    colour and exposure: on a grid of its pixels (every ``CHROMA_STEP``-th each way), their mean absolute
    colour about the grid's mean colour, their grey taken out, over the grid's mean grey level — (N,)
    values, 0 for a grey image (CRDLD's frames 0.014–0.14 at the 256×112 input, median 0.04; the sim's
    0.010–0.21)."""
    return colour_stats(pixels)[:, 3]


def lift_colour(pixels: torch.Tensor, floor: float = COLOUR_FLOOR,
                stats: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """The pixel values (0–255) ``pixels`` (N, 3, H, W) with each image whose ``relative_chroma`` is under
    ``floor`` lifted to it — every pixel's colour about the grid's mean colour scaled up, each pixel's grey
    and the image's cast kept (by at most ``MAX_LIFT``, clipped to 0–255) — and each image's factor (N,);
    ``pixels`` itself when no image is under it or ``floor`` is 0 (factors 1). ``stats``: their
    ``colour_stats``, when already known."""
    ones = torch.ones(pixels.shape[0])
    if floor <= 0:
        return pixels, ones
    stats = colour_stats(pixels) if stats is None else stats
    gain = (floor / stats[:, 3].clamp_min(1e-9)).clamp(1.0, MAX_LIFT).to(ones.dtype)
    if bool((gain <= 1.0).all()):
        return pixels, ones
    # what relative_chroma measures, scaled (so that it reaches the floor exactly, clipping aside): a
    # cast scaled too would be one the network never saw — the sim's frames are bluish-yellow, blue /
    # green 0.45–1.15 against CRDLD's 0.8–1.2
    centre = stats[:, :3].view(-1, 3, 1, 1).to(pixels.dtype)
    return (pixels + _own_colour(pixels, centre) * (gain.view(-1, 1, 1, 1) - 1.0)).clamp_(0.0, 255.0), gain


def blue_gains(pixels: torch.Tensor, floor: float = BLUE_FLOOR,
               stats: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """For the pixel values (0–255) ``pixels`` (N, 3, H, W): each image's three channel gains (N, 3) that
    give an image whose mean colour on the grid has a blue / green under ``floor`` more blue — blue / green
    raised to the floor while red / green and the mean of the three gains (1) stay, at most ×``MAX_LIFT`` in
    blue; the pixels times them, clipped to 0–255, are the lifted image (``input_kernels.normalise`` does both on
    its way to the network's input) — and each image's blue factor before that normalisation (N,). All ones
    for an image with blue enough, and when ``floor`` is 0. ``stats``: their ``colour_stats``, when known."""
    n = pixels.shape[0]
    ones = torch.ones(n)
    if floor <= 0:
        return torch.ones(n, 3), ones
    mean = (colour_stats(pixels) if stats is None else stats)[:, :3]
    gain = (floor * mean[:, 1] / mean[:, 2].clamp_min(1e-6)).clamp(1.0, MAX_LIFT).to(ones.dtype)
    if bool((gain <= 1.0).all()):
        return torch.ones(n, 3), ones
    gains = torch.stack([torch.ones_like(gain), torch.ones_like(gain), gain], 1)
    return gains / gains.mean(1, keepdim=True), gain
