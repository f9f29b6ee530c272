"""The learned reward (looking.reward): minus the TD loss, clipped, with an optional per-row contrast."""

from __future__ import annotations

import math

import pytest
import torch

from looking.reward import default_reward_bound, learned_reward


def test_the_reward_is_minus_the_loss_clipped_at_the_bound():
    td = torch.tensor([[0.5, 2.0], [7.0, 0.0]])
    torch.testing.assert_close(learned_reward(td, 5.0), torch.tensor([[-0.5, -2.0], [-5.0, 0.0]]))


def test_the_contrast_stretches_each_rows_reward_about_a_uniform_guess():
    k = 51
    centre = -math.log(k)
    td = torch.tensor([[3.0, 4.0], [3.0, 4.0]])
    out = learned_reward(td, 10.0, contrast=torch.tensor([1.0, 2.0]), num_atoms=k)
    torch.testing.assert_close(out[0], -td[0])  # a factor of 1 leaves the reward as it was
    torch.testing.assert_close(out[1], centre + 2.0 * (-td[1] - centre))
    # stretched rewards stay within [-bound, 0]
    far = learned_reward(torch.tensor([[0.1, 9.0]]), 6.0, contrast=torch.tensor([3.0]), num_atoms=k)
    assert float(far.max()) <= 0.0 and float(far.min()) >= -6.0


def test_the_default_bound_is_one_and_a_half_uniform_guesses():
    assert default_reward_bound(51) == pytest.approx(1.5 * math.log(51))
