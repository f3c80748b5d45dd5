"""The table of each shipped model on validation and test from the eval folders beside this file, written into
this folder's README.md and the model card (``python docs/results/models/table.py``)."""
from __future__ import annotations

import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
CARD = HERE.parents[2] / "croprow_perception" / "croprow_perception" / "models" / "README.md"
MODELS = [("croprow_unet_256x112", "**`croprow_unet_256x112.pt`** (default)", "256 × 112"),
          ("croprow_unet_224x160", "`croprow_unet_224x160.pt`", "224 × 160"),
          ("croprow_unet_192_strided", "`croprow_unet_192_strided.pt`", "192 × 192"),
          ("croprow_unet_192", "`croprow_unet_192.pt`", "192 × 192"),
          ("croprow_unet", "`croprow_unet.pt`", "256 × 256"),
          ("croprow_unet_256x112_lincoln_v2", "`croprow_unet_256x112_lincoln_v2.pt`", "256 × 112")]
HEAD = ("| file | input (w × h) | validation: 47 whole frames — Δθ / ΔLx2 (95 % interval), p95, off the row "
        "| test, once: 250 frames |\n|---|---|---|---|\n")


def cell(name: str, split: str, prefix: str) -> str:
    o = json.loads((HERE / f"{name}_{split}" / "eval.json").read_text())["overall"]
    (a, b), (c, d) = o["dtheta_interval_deg"], o["dlx2_interval_px"]
    return (f"[{o['dtheta_mean_deg']:.2f}° ({a:.2f}–{b:.2f}) / {o['dlx2_mean_px']:.2f} px ({c:.1f}–{d:.1f})]"
            f"({prefix}{name}_{split}/eval.md), p95 {o['dtheta_p95_deg']:.2f}° / {o['dlx2_p95_px']:.1f} px, "
            f"off the row {o['off_row']} ({100 * o['off_row_share']:.1f} %)")


def table(prefix: str) -> str:
    return HEAD + "".join(f"| {label} | {size} | {cell(n, 'val', prefix)} | {cell(n, 'test', prefix)} |\n"
                          for n, label, size in MODELS)


def replace_table(path: Path, prefix: str) -> None:
    text = path.read_text()
    start = text.index(HEAD.splitlines()[0])
    end = text.find("\n\n", start)
    end = len(text) if end < 0 else end + 1
    path.write_text(text[:start] + table(prefix) + text[end:])


if __name__ == "__main__":
    replace_table(HERE / "README.md", "")
    replace_table(CARD, "../../../docs/results/models/")
