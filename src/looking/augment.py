"""Random-shift augmentation of training windows (DrQ, Kostrikov et al. 2020; DrQ-v2).

Each window of a batch is padded by ``pad`` pixels (edge pixels repeated) and cropped back
to its size at one random offset, the same offset for every frame, position and scale of
that window: the pair x_j = (f_{j-1}, f_j) keeps its motion and the TD pair (x_j, x_{j+1})
stays one view. A foveal camera's scales all move by the same number of pixels (so by
different angles: scale k's pixel is 2**-k of the widest one's).

The learner applies it to the windows it trains on only; acting, evaluation and the
per-episode metrics never see shifted frames.
"""

from __future__ import annotations

import torch


def random_shift(frames: torch.Tensor, pad: int, generator: torch.Generator | None = None) -> torch.Tensor:
    """Shift every window of ``frames`` by up to ``pad`` pixels in each image axis.

    Args:
        frames: [B, T, N, H, W, 3] uint8 (or float) windows of T frames, N scales.
        pad: largest shift in pixels (0 returns ``frames`` itself).
        generator: source of the offsets (None: torch's global generator, which runs
            checkpoint and restore).

    Returns:
        A new tensor of the same shape and dtype; window b is
        ``pad_replicate(frames[b])[..., dy:dy + H, dx:dx + W, :]`` for its (dy, dx) in [0, 2 pad].
    """
    if pad < 0:
        raise ValueError(f"pad={pad} must be >= 0")
    if pad == 0:
        return frames
    offsets = torch.randint(0, 2 * pad + 1, (frames.shape[0], 2), generator=generator, device="cpu")
    # Two exact ways to the same crops: on a CPU, slices of one padded copy (2.3x to 3.5x
    # faster than the gathers at cpu-paper sizes; docs/benchmarks.md); elsewhere the gathers,
    # which take a fixed number of kernels where the slices take one per window.
    if frames.device.type == "cpu":
        return crop_by_slices(frames, offsets, pad)
    return crop_by_gather(frames, offsets.to(frames.device), pad)


def crop_by_slices(frames: torch.Tensor, offsets: torch.Tensor, pad: int) -> torch.Tensor:
    """Window b of ``frames`` [B, T, N, H, W, C], replicate-padded by ``pad`` and cropped at
    ``offsets[b]`` = (dy, dx) (a CPU tensor): one padded copy, then one slice per window."""
    b, t, n, h, w, c = frames.shape
    flat = frames.reshape(b, t * n, h, w, c)
    # Replicate padding as concatenations of the edge rows and columns (block copies, 1.6x
    # faster than index_select with clamped indices here).
    edge = [flat[:, :, :1].expand(-1, -1, pad, -1, -1), flat, flat[:, :, -1:].expand(-1, -1, pad, -1, -1)]
    padded = torch.cat(edge, dim=2)
    edge = [padded[:, :, :, :1].expand(-1, -1, -1, pad, -1), padded, padded[:, :, :, -1:].expand(-1, -1, -1, pad, -1)]
    padded = torch.cat(edge, dim=3)
    out = torch.empty_like(flat)
    for k, (dy, dx) in enumerate(offsets.tolist()):
        out[k] = padded[k, :, dy : dy + h, dx : dx + w]
    return out.view(b, t, n, h, w, c)


def crop_by_gather(frames: torch.Tensor, offsets: torch.Tensor, pad: int) -> torch.Tensor:
    """:func:`crop_by_slices` through clamped indices: row i of window b reads row
    clamp(i + dy - pad) of the original, so no padded copy is made (``offsets`` on the
    frames' device)."""
    b, t, n, h, w, c = frames.shape
    span_h = torch.arange(h, device=frames.device)
    span_w = torch.arange(w, device=frames.device)
    rows = (span_h[None] + offsets[:, :1] - pad).clamp_(0, h - 1)  # [B, H]
    cols = (span_w[None] + offsets[:, 1:] - pad).clamp_(0, w - 1)  # [B, W]
    flat = frames.reshape(b, t * n, h, w, c)
    gathered = flat.gather(2, rows[:, None, :, None, None].expand(b, t * n, h, w, c))
    gathered = gathered.gather(3, cols[:, None, None, :, None].expand(b, t * n, h, w, c))
    return gathered.view(b, t, n, h, w, c)
