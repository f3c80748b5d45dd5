"""What the blue lift costs on the node's path: `croprow bench perception`'s frame (the synthetic field,
1280×720 JPEG q80, which the lift raises: its light is yellow like the simulator's), decoded and detected
end to end by two detectors — the default (``colour.blue_floor`` 0.885) and one with the lift off — called
in turn frame by frame (``bench._times``), and their input preparation alone.

    python docs/results/perception_v2/blue_lift_mission_fix/blue_lift_time.py [--frames 300] [--threads 2]
"""
from __future__ import annotations

import argparse

import numpy as np

from croprow_msgs_py.codec import decode_compressed
from croprow_perception.detector import CropRowDetector, DetectorConfig
from croprow_perception.evaluation.bench import _times, bench_jpeg
from croprow_perception.segmentation.colour import ColourParams


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    data = bench_jpeg()
    on = CropRowDetector(DetectorConfig(threads=args.threads))
    off = CropRowDetector(DetectorConfig(threads=args.threads, colour=ColourParams(blue_floor=0.0)))
    rgb, size = decode_compressed(data, "jpeg", on.size)
    on.prepare(rgb)
    print(f"blue gain on this frame: {on.blue_gain:.3f}")

    def path(det):
        def run():
            img, sz = decode_compressed(data, "jpeg", det.size)
            det.detect(img, size=sz)
        return run

    e_on, e_off, p_on, p_off = _times([path(on), path(off), lambda: on.prepare(rgb), lambda: off.prepare(rgb)],
                                      args.frames)
    print(f"end to end, median ms: lift on {np.median(e_on):.2f}, off {np.median(e_off):.2f} "
          f"(paired median difference {np.median(e_on - e_off):+.2f})")
    print(f"resize + normalise (+ the colour checks), median ms: on {np.median(p_on):.3f}, off {np.median(p_off):.3f}")


if __name__ == "__main__":
    main()
