"""A slim U-Net for crop-row line segmentation (plain torch, no ROS)."""
from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn


@dataclass(frozen=True)
class UNetConfig:
    """Architecture of the network; stored inside every checkpoint."""

    in_channels: int = 3  # RGB (stored in every checkpoint)
    base_channels: int = 8
    depth: int = 4  # number of down-sampling stages
    input_size: int = 256  # the side of the square the image is resized to; its width with input_height
    # 2: the first level is a stride-2 convolution and the logits are up-sampled x2 at the end. The
    # full-resolution level is the costliest in memory traffic; without it the network takes about 0.6x
    # the time (models/README.md, croprow_unet_192_strided.pt; measure: croprow bench perception --model FILE)
    stem_stride: int = 1
    # > 0: the input is input_size wide and input_height high, not square. A 16:9 frame seen as 224x160
    # instead of 192x192 (3 % fewer pixels) has 1.17x the horizontal resolution, and a row's position is
    # read across the image (croprow_unet_224x160.pt: docs/results/perception_v2/wide_input/eval.md)
    input_height: int = 0

    def __post_init__(self) -> None:
        if self.stem_stride not in (1, 2):
            raise ValueError(f"stem_stride must be 1 or 2, got {self.stem_stride}")
        if self.input_height < 0:
            raise ValueError(f"input_height must be >= 0 (0: square), got {self.input_height}")

    @property
    def input_shape(self) -> tuple[int, int]:
        """(height, width) of the network's input."""
        return self.input_height or self.input_size, self.input_size


class _DoubleConv(nn.Sequential):
    def __init__(self, c_in: int, c_out: int, stride: int = 1) -> None:
        super().__init__(
            nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1, bias=False),
            nn.BatchNorm2d(c_out),
            nn.ReLU(inplace=True),
            nn.Conv2d(c_out, c_out, 3, padding=1, bias=False),
            nn.BatchNorm2d(c_out),
            nn.ReLU(inplace=True),
        )


class UNet(nn.Module):
    """Ronneberger's U-Net with configurable width/depth and bilinear up-sampling.

    Returns logits (N, 1, H, W); apply a sigmoid for row probability. With ``stem_stride`` 2 the
    full-resolution level is left out: the first level (``widths[1]`` channels at H/2) comes from a
    stride-2 convolution and the logits are up-sampled to H x W; the coarsest level stays at H/2**depth.
    """

    def __init__(self, config: UNetConfig = UNetConfig()) -> None:
        super().__init__()
        self.config = config
        widths = level_widths(config)
        levels = len(widths) - 1
        self.inc = _DoubleConv(config.in_channels, widths[0], stride=config.stem_stride)
        self.downs = nn.ModuleList(_DoubleConv(widths[i], widths[i + 1]) for i in range(levels))
        self.ups = nn.ModuleList(_DoubleConv(widths[i + 1] + widths[i], widths[i]) for i in reversed(range(levels)))
        self.head = nn.Conv2d(widths[0], 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        skips = [self.inc(x)]
        for down in self.downs:
            skips.append(down(F.max_pool2d(skips[-1], 2)))
        y = skips.pop()
        for up in self.ups:
            skip = skips.pop()
            y = F.interpolate(y, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            y = up(torch.cat([y, skip], dim=1))
        y = self.head(y)
        if y.shape[-2:] != x.shape[-2:]:
            y = F.interpolate(y, size=x.shape[-2:], mode="bilinear", align_corners=False)
        return y


def level_widths(config: UNetConfig) -> list[int]:
    """Channels of each level, finest first (the full-resolution level is dropped with a strided stem)."""
    widths = [config.base_channels * 2**i for i in range(config.depth + 1)]
    return widths[config.stem_stride - 1:]


def strided_from_full(full: UNet, strided: UNet) -> list[str]:
    """Copy a full-resolution U-Net's weights into a strided-stem one of the same widths and depth:
    its levels below the full-resolution one are the same layers (down-sampling block i + 1 → i; the
    decoder without its last block), and the stem's second convolution is the first down block's. The
    stem's first convolution and the head have other shapes and start fresh; their names are returned."""
    if full.config.stem_stride != 1 or strided.config.stem_stride != 2 or \
            (full.config.base_channels, full.config.depth) != (strided.config.base_channels, strided.config.depth):
        raise ValueError(f"cannot map {full.config} onto {strided.config}")
    source = full.state_dict()
    renamed = {}
    for name in strided.state_dict():
        part, _, rest = name.partition(".")
        if part == "downs":
            index, _, rest = rest.partition(".")
            renamed[name] = f"downs.{int(index) + 1}.{rest}"
        elif part == "inc" and not rest.startswith(("0.", "1.")):
            renamed[name] = f"downs.0.{rest}"
        elif part == "ups":
            renamed[name] = name
    target = strided.state_dict()
    copied = {k: source[v] for k, v in renamed.items() if source[v].shape == target[k].shape}
    strided.load_state_dict(copied, strict=False)
    return sorted(set(target) - set(copied))


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def _placed_as(conv: nn.Conv2d) -> dict:
    """The device and dtype of ``conv``'s weights, for a layer that replaces it: a model on a GPU
    stays there (a new layer is made on the CPU)."""
    return {"device": conv.weight.device, "dtype": conv.weight.dtype}


def _folded(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> nn.Conv2d:
    """``conv`` followed by ``bn`` (eval statistics) as one convolution with a bias, by hand, with no
    torch.fx or torch._dynamo (torch.nn.utils.fusion.fuse_conv_bn_eval differs in the last bit: rsqrt)."""
    fused = nn.Conv2d(conv.in_channels, conv.out_channels, conv.kernel_size, stride=conv.stride,
                      padding=conv.padding, bias=True, **_placed_as(conv))
    if conv.weight.is_meta:
        # no numbers to fold; torch's meta kernels for arithmetic are Python decompositions that import
        # torch._dynamo (and triton, which crashes some CUDA builds' processes)
        return fused
    with torch.no_grad():
        scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
        fused.weight.copy_(conv.weight * scale[:, None, None, None])
        base = conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean)
        fused.bias.copy_((base - bn.running_mean) * scale + bn.bias)
    return fused


def fuse_batchnorm(model: UNet) -> UNet:
    """Fold every BatchNorm into the preceding convolution (inference only, in place)."""
    for block in model.modules():
        if not isinstance(block, _DoubleConv):
            continue
        layers = list(block)
        for i, layer in enumerate(layers):
            if isinstance(layer, nn.BatchNorm2d) and isinstance(layers[i - 1], nn.Conv2d):
                block[i - 1] = _folded(layers[i - 1], layer)
                block[i] = nn.Identity()
    return model


def max_pool2(x: torch.Tensor) -> torch.Tensor:
    """``F.max_pool2d(x, 2)`` as the maxima of strided views of a channels-last tensor (an odd last row
    or column dropped, as there): the same numbers; 0.26 → 0.10 ms for 8 channels at 160×224, where
    PyTorch's pooling of 8-channel channels-last memory is slow."""
    h, w = x.shape[-2] // 2 * 2, x.shape[-1] // 2 * 2
    v = x.permute(0, 2, 3, 1)
    rows = torch.maximum(v[:, 0:h:2], v[:, 1:h:2])
    return torch.maximum(rows[:, :, 0:w:2], rows[:, :, 1:w:2]).permute(0, 3, 1, 2)


class _SplitUp(nn.Module):
    """A folded decoder block without its concatenation: the first convolution of ``cat([up, skip])``
    is the sum of one convolution of ``up`` and one of ``skip`` (its weights split by input channel),
    so the 24-, 48-, … channel tensor is never written."""

    def __init__(self, block: nn.Sequential, up_channels: int) -> None:
        super().__init__()
        conv = block[0]
        self.up = nn.Conv2d(up_channels, conv.out_channels, 3, padding=1, bias=True, **_placed_as(conv))
        self.skip = nn.Conv2d(conv.in_channels - up_channels, conv.out_channels, 3, padding=1, bias=False,
                              **_placed_as(conv))
        with torch.no_grad():
            self.up.weight.copy_(conv.weight[:, :up_channels])
            self.up.bias.copy_(conv.bias)
            self.skip.weight.copy_(conv.weight[:, up_channels:])
        self.rest = nn.Sequential(*[layer for layer in list(block)[1:] if not isinstance(layer, nn.Identity)])

    def plain_ops(self) -> tuple:
        """The block for ``_split_up``: its two first convolutions and the rest, as ``_conv_ops``."""
        return _conv_ops([self.up])[0], _conv_ops([self.skip])[0], _conv_ops(self.rest)

    def forward(self, up: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        return _split_up(self.plain_ops(), up, skip)


def _split_up(ops: tuple, up: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
    up_conv, skip_conv, rest = ops
    y = torch.conv2d(up, *up_conv)
    y += torch.conv2d(skip, *skip_conv)
    return _run_plain(rest, y)


def _conv_ops(layers) -> tuple:
    """A folded block for ``_run_plain``: (weight, bias, stride, padding) of each convolution, None for
    each (in-place) ReLU; the Identity left by each folded BatchNorm dropped."""
    return tuple(None if isinstance(layer, nn.ReLU) else (layer.weight, layer.bias, layer.stride, layer.padding)
                 for layer in layers if not isinstance(layer, nn.Identity))


def _run_plain(ops: tuple, y: torch.Tensor) -> torch.Tensor:
    """``_conv_ops`` applied by ``torch.conv2d`` and ``torch.relu_`` themselves: nn.Module's call machinery
    (hooks, a call per Identity and ReLU, parameters looked up through ``__getattr__``) is a visible share
    of a network this small's forward pass on a CPU, and skipping it changes no logit."""
    for op in ops:
        if op is None:
            torch.relu_(y)
        else:
            y = torch.conv2d(y, *op)
    return y


class InferenceUNet(nn.Module):
    """A trained UNet for inference: BatchNorm folded, channels-last, and three rewrites that compute the
    same function in fewer passes over memory — pooling by strided maxima, decoder blocks without their
    concatenation (``_SplitUp``) and the 1×1 head as one matrix product over channels. Outputs within
    2e-5 of the UNet's logits (tests/test_train.py holds it to that). Its layers run as plain calls (``_run_plain``),
    without nn.Module's call machinery, to the same logits. What the network costs a frame: ``croprow bench
    perception`` (docs/results/perception_v2/flip_below/bench_perception.md)."""

    def __init__(self, model: UNet) -> None:
        super().__init__()
        self._plain = None  # the layers as plain calls, made on the first forward pass (``_plain_ops``)
        folded = fuse_batchnorm(copy.deepcopy(model)).eval()
        self.config = model.config
        widths = level_widths(model.config)
        self.inc, self.downs = folded.inc, folded.downs
        self.ups = nn.ModuleList(_SplitUp(block, widths[i + 1])
                                 for i, block in zip(reversed(range(len(widths) - 1)), folded.ups))
        self.head_weight = nn.Parameter(folded.head.weight.detach().reshape(1, -1).t().contiguous(),
                                        requires_grad=False)
        self.head_bias = nn.Parameter(folded.head.bias.detach().clone(), requires_grad=False)
        self.to(memory_format=torch.channels_last).eval()

    def _apply(self, *args, **kwargs):
        # the plain calls hold the parameters themselves: made again after anything (.to(), .half())
        # that may have replaced them
        self._plain = None
        return super()._apply(*args, **kwargs)

    def _plain_ops(self) -> tuple:
        if self._plain is None:
            self._plain = (_conv_ops(self.inc), tuple(_conv_ops(down) for down in self.downs),
                           tuple(up.plain_ops() for up in self.ups), self.head_bias, self.head_weight)
        return self._plain

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        inc, downs, ups, head_bias, head_weight = self._plain_ops()
        skips = [_run_plain(inc, x)]
        for ops in downs:
            skips.append(_run_plain(ops, max_pool2(skips[-1])))
        y = skips.pop()
        for ops in ups:
            skip = skips.pop()
            y = _split_up(ops, F.interpolate(y, size=skip.shape[-2:], mode="bilinear", align_corners=False), skip)
        n, c, h, w = y.shape
        y = torch.addmm(head_bias, y.permute(0, 2, 3, 1).reshape(-1, c), head_weight)
        y = y.reshape(n, h, w, 1).permute(0, 3, 1, 2)
        if y.shape[-2:] != x.shape[-2:]:
            y = F.interpolate(y, size=x.shape[-2:], mode="bilinear", align_corners=False)
        return y
