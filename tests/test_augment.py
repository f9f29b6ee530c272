"""Random-shift augmentation (looking.augment): a crop of the edge-padded window, one offset per window."""

from __future__ import annotations

import pytest
import torch


def test_random_shift_is_a_crop_of_the_replicate_padded_window_shared_by_its_frames():
    from looking.augment import random_shift

    gen = torch.Generator().manual_seed(0)
    frames = torch.randint(0, 256, (6, 4, 2, 9, 9, 3), dtype=torch.uint8, generator=gen)
    assert random_shift(frames, 0) is frames
    torch.manual_seed(1)
    shifted = random_shift(frames, 2)
    torch.manual_seed(1)
    offsets = torch.randint(0, 5, (6, 2))
    for b in range(6):
        dy, dx = offsets[b].tolist()
        flat = frames[b].reshape(8, 9, 9, 3).permute(0, 3, 1, 2).float()
        padded = torch.nn.functional.pad(flat, (2, 2, 2, 2), mode="replicate")
        expect = padded[:, :, dy : dy + 9, dx : dx + 9].permute(0, 2, 3, 1).reshape(4, 2, 9, 9, 3).to(torch.uint8)
        assert torch.equal(shifted[b], expect)  # one offset for every frame and scale of the window
    # both ways to the crops (slices on a CPU, gathers elsewhere) give the same windows
    from looking.augment import crop_by_gather, crop_by_slices

    assert torch.equal(crop_by_gather(frames, offsets, 2), shifted) and torch.equal(crop_by_slices(frames, offsets, 2), shifted)
    with pytest.raises(ValueError):
        random_shift(frames, -1)
