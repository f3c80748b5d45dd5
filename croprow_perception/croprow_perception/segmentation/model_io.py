"""Checkpoint files and the image → tensor preprocessing shared by training and inference."""
from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from .unet import UNet, UNetConfig

MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32) * 255
STD = np.array([0.229, 0.224, 0.225], dtype=np.float32) * 255
MODELS = Path(__file__).resolve().parents[1] / "models"  # croprow_perception/models (package data)
# four seeds of the 192 px network fine-tuned at a 256x112 input, averaged, then two seeds fine-tuned
# briefly from that soup and averaged again: CRDLD test
# 0.98° / 7.23 px against the four-seed soup's 1.01° / 7.37 and the 224x160 network's 1.05° / 7.54, 0.87-0.91x
# the latter's time end to end, and under nine mild camera faults 1.03° against 1.17° (models/README.md)
DEFAULT_MODEL = MODELS / "croprow_unet_256x112.pt"


from croprow_msgs_py.errors import ModelLoadError  # noqa: E402  (re-exported)

MEAN_T = torch.from_numpy(MEAN).view(1, 3, 1, 1)
STD_T = torch.from_numpy(STD).view(1, 3, 1, 1)


def to_input(images: np.ndarray, channels_last: bool = False) -> torch.Tensor:
    """(N,H,W,3) or (H,W,3) RGB uint8 → normalised (N,3,H,W) float tensor. ``channels_last``: left in
    torch's channels-last memory layout, which is the (N,H,W,3) array's own, so nothing is transposed
    (1.7 → 0.9 ms at 192² here, the detector's path); else contiguous, as training batches it."""
    if images.ndim == 3:
        images = images[None]
    x = torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float().sub_(MEAN_T).div_(STD_T)
    return x if channels_last else x.contiguous()


def save_checkpoint(path: Path, model: UNet, extra: dict | None = None, half: bool = True) -> None:
    """Write config + weights (fp16 by default to keep the shipped file small)."""
    state = {k: (v.half() if half and v.is_floating_point() else v) for k, v in model.state_dict().items()}
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(str(path) + ".tmp")
    torch.save({"format": "croprow-unet/1", "config": asdict(model.config), "state_dict": state,
                "extra": extra or {}}, tmp)
    tmp.replace(path)


def load_checkpoint(path: Path | str | None = None, device: str = "cpu") -> tuple[UNet, dict]:
    """Load a croprow checkpoint; raises ModelLoadError with a readable reason. A bare file name that
    is not in the working folder names one of the shipped models (e.g. ``croprow_unet_192.pt``)."""
    path = Path(path) if path else DEFAULT_MODEL
    if not path.is_file() and path.parent == Path(".") and (MODELS / path).is_file():
        path = MODELS / path
    if not path.is_file():
        raise ModelLoadError(f"model file not found: {path}")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for corrupt files
        # the first sentence only: for a text file torch's weights_only message runs to a dozen lines
        reason = (str(exc).strip().splitlines() or [""])[0].split(". ")[0].rstrip(".")[:160]
        raise ModelLoadError(f"model file {path} is not a readable torch checkpoint "
                             f"({exc.__class__.__name__}: {reason})") from exc
    if not isinstance(blob, dict) or blob.get("format") != "croprow-unet/1":
        raise ModelLoadError(f"model file {path} is not a croprow U-Net checkpoint")
    try:
        config = UNetConfig(**blob["config"])
        if config.in_channels != 3:
            raise ValueError(f"{config.in_channels} input channels (croprow models take RGB)")
        model = UNet(config)
        model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in blob["state_dict"].items()})
    except Exception as exc:
        raise ModelLoadError(f"model file {path} does not match the U-Net definition: {exc}") from exc
    return model.to(device).eval(), blob.get("extra", {})
