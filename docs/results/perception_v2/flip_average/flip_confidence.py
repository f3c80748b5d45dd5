"""With ``network.flip_average`` the line's confidence (the averaged map's probability
along the line, ``tsm.line_support``) ranks the error less well than the default's (CRDLD test ρ −0.27
against −0.33). The two maps it averages are two networks' views of one frame: does their disagreement
say more? For each frame the averaged map's line (as the detector finds it) and its error, and
candidate confidences, each with its Spearman ρ against |Δθ| and the mean |Δθ| of the least
confident tenth:

- ``support``: the averaged map's probability along the line (what the detector reports now);
- ``support, lower``: the lower of the two maps' probabilities along that line;
- ``agreement``: −(|Δ top| + |Δ bottom|) between the lines the two maps give on their own (px);
- ``support × agreement``: support · exp(−(|Δ top| + |Δ bottom|) / 10 px).

    python docs/results/perception_v2/flip_average/flip_confidence.py --data ../shared/data/crdld_v1 \\
        [--sim runs/simheld7]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from croprow_perception.detector import CropRowDetector, DetectorConfig, NetworkParams
from croprow_perception.evaluation.evaluate import labelled_frames
from croprow_perception.evaluation.metrics import line_error
from croprow_perception.rowline.tsm import line_support, triangle_scan


def ranks(v: np.ndarray) -> np.ndarray:
    return np.argsort(np.argsort(v, kind="stable"), kind="stable").astype(float)


def report(name: str, conf: dict[str, list[float]], err: list[float]) -> None:
    e = np.array(err)
    k = max(1, round(0.1 * len(e)))
    for what, c in conf.items():
        c = np.array(c)
        rho = float(np.corrcoef(ranks(c), ranks(e))[0, 1])
        low = np.argsort(c, kind="stable")[:k]
        print(f"{name}: {what:22s} ρ {rho:+.3f}, least confident tenth {e[low].mean():.2f}° (others "
              f"{np.delete(e, low).mean():.2f}°)")


@torch.inference_mode()
def probe(det: CropRowDetector, folder: Path, upright_only: bool) -> None:
    conf: dict[str, list[float]] = {"support": [], "support, lower": [], "agreement": [], "support × agreement": []}
    err: list[float] = []
    for _, rgb, truth in labelled_frames(folder, desc=folder.name):
        if upright_only and abs(truth.theta_deg) > 20:
            continue
        x = det.prepare(rgb)
        both = torch.sigmoid(det.model(torch.cat([x, x.flip(3)]).contiguous(memory_format=torch.channels_last)))
        a, b = both[0, 0].numpy(), np.ascontiguousarray(both[1, 0].flip(1).numpy())
        avg = np.ascontiguousarray((a + b) * 0.5)
        line = triangle_scan(avg, det.tsm)
        if line is None:
            continue
        la, lb = triangle_scan(a, det.tsm), triangle_scan(b, det.tsm)
        e = line_error("x", line.scaled(rgb.shape[1], rgb.shape[0]), truth)
        err.append(e.dtheta_deg)
        sup = line.confidence
        lower = min(line_support(m, line.lx1, line.lx2, line.anchor_y) for m in (a, b))
        d = abs(la.lx1 - lb.lx1) + abs(la.lx2 - lb.lx2) if la is not None and lb is not None else 1e3
        conf["support"].append(sup)
        conf["support, lower"].append(lower)
        conf["agreement"].append(-d)
        conf["support × agreement"].append(sup * np.exp(-d / 10.0))
    report(folder.name + (" (upright)" if upright_only else ""), conf, err)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="CRDLD folder with train/ and test/")
    ap.add_argument("--sim", type=Path, default=None, help="a rendered labelled set too")
    args = ap.parse_args()
    det = CropRowDetector(DetectorConfig(threads=2, network=NetworkParams(flip_average=True)))
    probe(det, args.data / "test", False)
    probe(det, args.data / "train", True)
    if args.sim:
        probe(det, args.sim, False)


if __name__ == "__main__":
    main()
