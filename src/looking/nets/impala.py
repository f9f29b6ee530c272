"""IMPALA's convolutional residual torso (Espeholt et al. 2018), without its LSTM."""

from __future__ import annotations

import torch
from torch import nn


class ResidualBlock(nn.Module):
    """relu, conv3x3, relu, conv3x3, plus the input."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.conv0 = nn.Conv2d(channels, channels, 3, padding=1)
        self.conv1 = nn.Conv2d(channels, channels, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: [B, C, H, W] -> same shape."""
        y = self.conv0(torch.relu(x))
        y = self.conv1(torch.relu(y))
        return x + y


class ImpalaTorso(nn.Module):
    """Groups of (conv3x3, maxpool 3x3 stride 2, residual blocks), then relu and flatten.

    Args:
        in_channels: channels of the stacked input (2 frames x N scales x 3 colours).
        resolution: input height and width.
        channels: output channels of each group (IMPALA: 16, 32, 32).
        blocks: residual blocks per group (IMPALA: 2; 0 leaves conv and pool alone).
    """

    def __init__(self, in_channels: int, resolution: int, channels: tuple[int, ...] = (16, 32, 32), blocks: int = 2) -> None:
        super().__init__()
        if blocks < 0:
            raise ValueError(f"ImpalaTorso blocks={blocks} must be >= 0")
        layers: list[nn.Module] = []
        c, size = in_channels, resolution
        for out in channels:
            layers += [nn.Conv2d(c, out, 3, padding=1), nn.MaxPool2d(3, stride=2, padding=1)]
            layers += [ResidualBlock(out) for _ in range(blocks)]
            c, size = out, (size + 1) // 2
        self.body = nn.Sequential(*layers)
        self.out_features = c * size * size

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: [B, C, H, W] float in [0, 1] -> [B, out_features]."""
        return torch.flatten(torch.relu(self.body(x)), 1)


def frames_to_input(frames: torch.Tensor, channels_last: bool = True) -> torch.Tensor:
    """Stack frame pairs into the torso's input.

    Args:
        frames: [B, 2, N, H, W, 3] uint8, the frames at t-1 and t, all scales.
        channels_last: return a tensor in channels-last memory format (no extra copy
            when the convolution runs channels-last, which is faster on CPU).

    Returns:
        [B, 2 * N * 3, H, W] float32 in [0, 1]; channel order (frame, scale, colour).
    """
    b, two, n, h, w, c = frames.shape
    if channels_last:
        x = frames.permute(0, 3, 4, 1, 2, 5).reshape(b, h, w, two * n * c).permute(0, 3, 1, 2)
    else:
        x = frames.permute(0, 1, 2, 5, 3, 4).reshape(b, two * n * c, h, w)
    return x.float().div_(255.0)
