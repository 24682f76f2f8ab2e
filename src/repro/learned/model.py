"""FC-DenseNet ("The One Hundred Layers Tiramisu", Jegou et al. 2017) as a regression network.

The paper's appendix gives the hyperparameters (:data:`PAPER`): in_channels 4 (the height map
and Psi_1..3), down_blocks (4, 5, 7, 7, 12, 12), up_blocks (12, 12, 7, 7, 5, 4),
bottleneck_layers 15, growth_rate 16, out_chans_first_conv 48, n_classes 4 (G_3, V_1, V_2, V_3).
Layers: a 3 x 3 first convolution; dense blocks of BN-ReLU-3x3 conv-dropout(0.2) layers, each
layer's output concatenated to its input; transitions down (BN-ReLU-1x1 conv-dropout, 2 x 2 max
pool); transitions up (3 x 3 transposed convolution, stride 2, centre-cropped to the skip);
skip concatenation; on the way up a block passes on only its new feature maps, except the last;
a 1 x 1 convolution to ``n_classes`` with no softmax (the targets are real-valued gains).
Six pooling levels: the map side must be a multiple of 64 (128 is).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

__all__ = ["TiramisuConfig", "PAPER", "REDUCED", "FCDenseNet", "n_parameters"]


@dataclass(frozen=True)
class TiramisuConfig:
    in_channels: int = 4
    down_blocks: tuple = (4, 5, 7, 7, 12, 12)
    up_blocks: tuple = (12, 12, 7, 7, 5, 4)
    bottleneck_layers: int = 15
    growth_rate: int = 16
    out_chans_first_conv: int = 48
    n_classes: int = 4
    dropout: float = 0.2

    def to_dict(self) -> dict:
        return asdict(self)


PAPER = TiramisuConfig()
# For the CPU profiles: the same code, about 0.8 M parameters.
REDUCED = TiramisuConfig(down_blocks=(2, 3, 4, 4, 5, 5), up_blocks=(5, 5, 4, 4, 3, 2), bottleneck_layers=6,
                         growth_rate=8, out_chans_first_conv=24)


class _DenseLayer(nn.Sequential):
    def __init__(self, c_in: int, growth: int, dropout: float):
        super().__init__(nn.BatchNorm2d(c_in), nn.ReLU(inplace=True),
                         nn.Conv2d(c_in, growth, 3, padding=1, bias=True), nn.Dropout2d(dropout))


class _DenseBlock(nn.Module):
    """``n_layers`` dense layers; returns input and all new maps, or (``new_only``) the new maps."""

    def __init__(self, c_in: int, growth: int, n_layers: int, dropout: float, new_only: bool = False):
        super().__init__()
        self.new_only = new_only
        self.layers = nn.ModuleList(_DenseLayer(c_in + i * growth, growth, dropout) for i in range(n_layers))

    def forward(self, x):
        new = []
        for layer in self.layers:
            out = layer(x)
            x = torch.cat([x, out], 1)
            new.append(out)
        return torch.cat(new, 1) if self.new_only else x


class _TransitionDown(nn.Sequential):
    def __init__(self, c: int, dropout: float):
        super().__init__(nn.BatchNorm2d(c), nn.ReLU(inplace=True), nn.Conv2d(c, c, 1, bias=True),
                         nn.Dropout2d(dropout), nn.MaxPool2d(2))


class _TransitionUp(nn.Module):
    def __init__(self, c_in: int, c_out: int):
        super().__init__()
        self.conv = nn.ConvTranspose2d(c_in, c_out, 3, stride=2, padding=0, bias=True)

    def forward(self, x, skip):
        out = self.conv(x)
        h, w = skip.shape[2:]
        top = (out.shape[2] - h) // 2
        left = (out.shape[3] - w) // 2
        return torch.cat([out[:, :, top : top + h, left : left + w], skip], 1)


class FCDenseNet(nn.Module):
    """FC-DenseNet for dense regression: (B, in_channels, H, W) -> (B, n_classes, H, W)."""

    def __init__(self, config: TiramisuConfig = PAPER):
        super().__init__()
        c = config
        if len(c.down_blocks) != len(c.up_blocks):
            raise ValueError("down_blocks and up_blocks must have the same length")
        self.config = c
        self.first = nn.Conv2d(c.in_channels, c.out_chans_first_conv, 3, padding=1, bias=True)
        ch = c.out_chans_first_conv
        skips = []
        self.down = nn.ModuleList()
        self.pools = nn.ModuleList()
        for n in c.down_blocks:
            self.down.append(_DenseBlock(ch, c.growth_rate, n, c.dropout))
            ch += c.growth_rate * n
            skips.insert(0, ch)
            self.pools.append(_TransitionDown(ch, c.dropout))
        self.bottleneck = _DenseBlock(ch, c.growth_rate, c.bottleneck_layers, c.dropout, new_only=True)
        prev = c.growth_rate * c.bottleneck_layers
        self.ups = nn.ModuleList()
        self.up = nn.ModuleList()
        for i, n in enumerate(c.up_blocks):
            self.ups.append(_TransitionUp(prev, prev))
            ch = prev + skips[i]
            last = i == len(c.up_blocks) - 1
            self.up.append(_DenseBlock(ch, c.growth_rate, n, c.dropout, new_only=not last))
            prev = c.growth_rate * n
            ch += prev
        self.final = nn.Conv2d(ch, c.n_classes, 1, bias=True)

    def forward(self, x):
        levels = 2 ** len(self.config.down_blocks)
        if x.shape[2] % levels or x.shape[3] % levels:
            raise ValueError(f"input sides must be multiples of {levels}, got {tuple(x.shape[2:])}")
        out = self.first(x)
        skips = []
        for block, pool in zip(self.down, self.pools):
            out = block(out)
            skips.append(out)
            out = pool(out)
        out = self.bottleneck(out)
        for trans, block in zip(self.ups, self.up):
            out = block(trans(out, skips.pop()))
        return self.final(out)


def n_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
