"""Session 13's probe: a centred window of the 16:9 frame (a share of its width) fed to the network,
its line carried back into the whole frame and scored against the whole frame's labelled row.

    python docs/results/perception_v2/wide_input/window_probe.py croprow_unet_192.pt test 1.0 0.875 0.75 0.625
    python docs/results/perception_v2/wide_input/window_probe.py croprow_unet_192.pt train 1.0 0.875 0.75

(model: a checkpoint or "default"; the split of ../shared/data/crdld_v1; train: the upright frames.)
"""
import sys
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from camera_aspect import WIDE, in_whole_frame  # noqa: E402

from croprow_perception.categories import auto_categories
from croprow_perception.dataset import list_pairs, read_label, read_rgb
from croprow_perception.detector import CropRowDetector
from croprow_perception.groundtruth import central_row_from_label
from croprow_perception.metrics import by_category, line_error, summarise


def main() -> None:
    model, split, shares = sys.argv[1], sys.argv[2], [float(v) for v in sys.argv[3:]]
    det = CropRowDetector(None if model == "default" else model, threads=2)
    errs: dict[float, list] = {s: [] for s in shares}
    for img_p, lab_p in tqdm(list_pairs(f"../shared/data/crdld_v1/{split}"), file=sys.stderr):
        sq = read_rgb(img_p)
        truth = central_row_from_label(read_label(lab_p))
        if truth is None or (split == "train" and abs(truth.theta_deg) >= 20):
            continue
        truth = truth.scaled(512, 512)
        cats = ("all",) + auto_categories(sq, truth)
        rgb = cv2.resize(sq, (WIDE, 512), interpolation=cv2.INTER_LINEAR)
        for s in shares:
            w = int(round(WIDE * s))
            x0 = (WIDE - w) // 2
            line = det.detect(np.ascontiguousarray(rgb[:, x0:x0 + w])).line
            line = line and in_whole_frame(line, x0, 0).scaled(512, 512)
            errs[s].append(line_error(img_p.stem, line, truth, cats))
    for s, e in errs.items():
        a, c = summarise(e), by_category(e)
        worst = max((v["dtheta_mean_deg"], k) for k, v in c.items() if v["dtheta_mean_deg"] is not None)
        print(f"{split} share {s:.3f}: {a['dtheta_mean_deg']:.2f} deg / {a['dlx2_mean_px']:.2f} px, detected "
              f"{a['detection_rate']:.3f}; worst {worst[1]} {worst[0]:.2f}; "
              + ", ".join(f"{k.removeprefix('auto: ')} {v['dtheta_mean_deg']:.2f}" for k, v in c.items()), flush=True)


if __name__ == "__main__":
    main()
