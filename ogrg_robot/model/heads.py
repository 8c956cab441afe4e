"""The task-specific FCN head, paper eq 5: Y4 = V4; Yi = Conv([Up(Y_{i+1}); V_i]) for i = 3, 2, 1.

Conv is a 3x3 convolution + batch norm + ReLU, Up is bilinear up-sampling. The head works at
stride 4 (Y1 is at a quarter of the input) and its output is then up-sampled to the input
size. Its widths are small on purpose: at stride 4 a wide 3x3 decoder costs more than the
whole backbone on a CPU.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def conv_bn_relu(in_ch: int, out_ch: int, k: int = 3) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(in_ch, out_ch, k, padding=k // 2, bias=False), nn.BatchNorm2d(out_ch),
                         nn.ReLU(inplace=True))


class FCNHead(nn.Module):
    """Decodes four stage features (NHWC, channels C1..C4) to ``out_channels`` maps at the input size."""

    def __init__(self, in_channels: tuple[int, int, int, int], hidden: tuple[int, int, int], out_channels: int):
        super().__init__()
        c1, c2, c3, c4 = in_channels
        h3, h2, h1 = hidden
        # Each stage's features are layer-normed first (as LAVT does before its decoder).
        self.norms = nn.ModuleList(nn.LayerNorm(c) for c in in_channels)
        self.conv3 = conv_bn_relu(c4 + c3, h3)
        self.conv2 = conv_bn_relu(h3 + c2, h2)
        self.conv1 = conv_bn_relu(h2 + c1, h1)
        self.predict = nn.Conv2d(h1, out_channels, 1)

    def decode(self, feats: list[torch.Tensor]) -> torch.Tensor:
        """Y1: the decoded features at stride 4, before the 1x1 prediction."""
        v = [norm(f).permute(0, 3, 1, 2) for norm, f in zip(self.norms, feats)]  # NCHW
        y = v[3]
        for conv, skip in ((self.conv3, v[2]), (self.conv2, v[1]), (self.conv1, v[0])):
            y = F.interpolate(y, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            y = conv(torch.cat([y, skip], dim=1))
        return y

    def forward(self, feats: list[torch.Tensor], out_size: tuple[int, int]) -> torch.Tensor:
        return upsample(self.predict(self.decode(feats)), out_size)


def upsample(maps: torch.Tensor, out_size: tuple[int, int] | torch.Size) -> torch.Tensor:
    return F.interpolate(maps, size=out_size, mode="bilinear", align_corners=False)
