"""Known values of the categorical projection and the distributional TD loss."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from looking.losses import (
    categorical_kl,
    categorical_l2_project,
    categorical_l2_project_even,
    categorical_mean,
    categorical_td_loss,
    sensor_supports,
    uniform_support,
)

ATOMS = torch.tensor([0.0, 1.0, 2.0, 3.0, 4.0])


def _delta(value: float, z=ATOMS) -> torch.Tensor:
    return categorical_l2_project(torch.tensor([value]), torch.tensor([1.0]), z)


def test_delta_on_an_atom():
    assert torch.equal(_delta(2.0), torch.tensor([0.0, 0.0, 1.0, 0.0, 0.0]))


def test_delta_between_atoms_splits_by_distance():
    assert torch.allclose(_delta(1.25), torch.tensor([0.0, 0.75, 0.25, 0.0, 0.0]))
    assert torch.allclose(_delta(3.5), torch.tensor([0.0, 0.0, 0.0, 0.5, 0.5]))


def test_supports_clipped_at_both_ends():
    assert torch.equal(_delta(-7.0), torch.tensor([1.0, 0.0, 0.0, 0.0, 0.0]))
    assert torch.equal(_delta(9.0), torch.tensor([0.0, 0.0, 0.0, 0.0, 1.0]))


def test_non_uniform_target_support():
    z = torch.tensor([0.0, 1.0, 3.0])
    assert torch.allclose(_delta(2.5, z), torch.tensor([0.0, 0.25, 0.75]))


def _reference_project(z_p: np.ndarray, probs: np.ndarray, z_q: np.ndarray) -> np.ndarray:
    """C51's projection written as a loop over source atoms (Bellemare et al. 2017, alg. 1)."""
    out = np.zeros(len(z_q))
    dz = z_q[1] - z_q[0]
    for z, p in zip(np.clip(z_p, z_q[0], z_q[-1]), probs):
        b = (z - z_q[0]) / dz
        lo, hi = int(math.floor(b)), int(math.ceil(b))
        if lo == hi:
            out[lo] += p
        else:
            out[lo] += p * (hi - b)
            out[hi] += p * (b - lo)
    return out


def test_matches_c51_reference_on_random_distributions():
    rng = np.random.default_rng(0)
    z_q = np.linspace(-10, 10, 51)
    for _ in range(20):
        r, discount = rng.uniform(-5, 5), rng.uniform(0, 1)
        probs = rng.dirichlet(np.ones(51))
        z_p = r + discount * z_q
        ours = categorical_l2_project(torch.tensor(z_p), torch.tensor(probs), torch.tensor(z_q)).numpy()
        np.testing.assert_allclose(ours, _reference_project(z_p, probs, z_q), atol=1e-10)
        assert ours.sum() == pytest.approx(1.0)


def test_projection_broadcasts_per_sensor_supports():
    supports = sensor_supports(torch.tensor([[0.0, 1.0], [-2.0, 2.0]]), gamma_pred=0.5, num_atoms=5)
    assert torch.allclose(supports[0], torch.linspace(0, 2, 5)) and torch.allclose(supports[1], torch.linspace(-4, 4, 5))
    values = torch.tensor([[[1.0], [0.0]]])  # [1, S=2, Kp=1]
    out = categorical_l2_project(values, torch.ones(1, 2, 1), supports)
    assert torch.allclose(out[0, 0], torch.tensor([0.0, 0.0, 1.0, 0.0, 0.0]))
    assert torch.allclose(out[0, 1], torch.tensor([0.0, 0.0, 1.0, 0.0, 0.0]))


def test_td_loss_known_value_and_no_target_gradient():
    logits_tm1 = torch.zeros(1, 5, requires_grad=True)  # uniform prediction
    logits_t = torch.full((1, 5), -1e9)
    logits_t[0, 0] = 0.0  # the bootstrap is a point mass on atom 0
    logits_t.requires_grad_(True)
    loss = categorical_td_loss(logits_tm1, ATOMS, torch.tensor([1.5]), torch.tensor([0.5]), logits_t, ATOMS)
    # target = delta at 1.5 + 0.5 * 0 = 1.5 -> mass 0.5 on atoms 1 and 2; CE against uniform = ln 5
    assert loss.item() == pytest.approx(math.log(5.0), abs=1e-6)
    loss.sum().backward()
    assert logits_t.grad is None or torch.all(logits_t.grad == 0)
    assert logits_tm1.grad is not None and logits_tm1.grad.abs().sum() > 0


def test_td_loss_leading_axes():
    logits_tm1 = torch.randn(4, 3, 2, 5)
    logits_t = torch.randn(4, 3, 2, 5)
    r, d = torch.randn(4, 3, 2), torch.rand(4, 3, 2)
    loss = categorical_td_loss(logits_tm1, ATOMS, r, d, logits_t, ATOMS)
    assert loss.shape == (4, 3, 2)
    single = categorical_td_loss(logits_tm1[1, 2, 0], ATOMS, r[1, 2, 0], d[1, 2, 0], logits_t[1, 2, 0], ATOMS)
    assert torch.allclose(loss[1, 2, 0], single)


def test_kl_is_cross_entropy_minus_entropy_and_zero_when_exact():
    target = torch.tensor([0.0, 0.5, 0.5, 0.0, 0.0])
    logits = torch.log(torch.tensor([0.1, 0.4, 0.4, 0.05, 0.05]))
    ce = -(target * torch.log_softmax(logits, -1)).sum()
    entropy = -(0.5 * math.log(0.5)) * 2
    assert categorical_kl(target, logits).item() == pytest.approx(ce.item() - entropy, abs=1e-6)
    assert categorical_kl(target, torch.log(target + 1e-30)).item() == pytest.approx(0.0, abs=1e-6)


def test_mean_and_uniform_support():
    atoms = uniform_support(-2.0, 2.0, 5)
    assert torch.allclose(atoms, torch.tensor([-2.0, -1.0, 0.0, 1.0, 2.0]))
    logits = torch.log(torch.tensor([0.0, 0.5, 0.0, 0.5, 0.0]) + 1e-30)
    assert categorical_mean(logits, atoms).item() == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("value", [-7.0, 0.0, 1.25, 2.0, 3.5, 4.0, 9.0])
def test_even_projection_known_values(value):
    """The O(K) form gives the general form's known values: on an atom, between, clipped."""
    even = categorical_l2_project_even(torch.tensor([value]), torch.tensor([1.0]), ATOMS)
    assert torch.allclose(even, _delta(value), atol=1e-7)
    assert even.sum().item() == pytest.approx(1.0)


def test_even_projection_equals_general_form_per_sensor_supports():
    """Random bootstraps on per-sensor supports ([S, K], leading batch axes, sources past both
    ends and exactly on atoms): the O(K) form equals the [K, K] form to float rounding."""
    gen = torch.Generator().manual_seed(0)
    supports = sensor_supports(torch.tensor([[0.0, 1.0], [-2.0, 3.0], [0.5, 0.6]]), gamma_pred=0.9, num_atoms=33)
    r = torch.randn(4, 6, 3, generator=gen) * 8.0  # many sources fall outside the supports
    discount = torch.rand(4, 6, 3, generator=gen)
    discount[0] = 1.0  # r + atoms: sources off the grid by r only
    r[0, 0] = 0.0  # sources exactly on the target atoms
    z_p = r[..., None] + discount[..., None] * supports
    probs = torch.softmax(torch.randn(4, 6, 3, 33, generator=gen), dim=-1)
    even = categorical_l2_project_even(z_p, probs, supports)
    general = categorical_l2_project(z_p, probs, supports)
    assert even.shape == general.shape == (4, 6, 3, 33)
    torch.testing.assert_close(even, general, atol=2e-6, rtol=0.0)
    torch.testing.assert_close(even.sum(-1), torch.ones(4, 6, 3))


def test_even_projection_single_support_broadcasts_and_one_atom():
    """A [K] support against [B, K] sources (the critic's case), and a one-atom support."""
    z_q = torch.linspace(-10.0, 10.0, 51, dtype=torch.float64)
    rng = np.random.default_rng(1)
    z_p = torch.tensor(rng.uniform(-5, 5, (8, 1)) + rng.uniform(0, 1, (8, 1)) * z_q.numpy())
    probs = torch.tensor(rng.dirichlet(np.ones(51), size=8))
    even = categorical_l2_project_even(z_p, probs, z_q).numpy()
    for row in range(8):
        np.testing.assert_allclose(even[row], _reference_project(z_p[row].numpy(), probs[row].numpy(), z_q.numpy()), atol=1e-10)
    one = categorical_l2_project_even(torch.tensor([[3.0, -1.0]]), torch.tensor([[0.25, 0.75]]), torch.tensor([2.0]))
    assert torch.allclose(one, torch.tensor([[1.0]]))


def test_td_loss_evenly_spaced_matches_general():
    gen = torch.Generator().manual_seed(3)
    logits_tm1, logits_t = torch.randn(2, 7, 5, generator=gen)
    r, d = torch.randn(7, generator=gen) * 3, torch.rand(7, generator=gen)
    general = categorical_td_loss(logits_tm1, ATOMS, r, d, logits_t, ATOMS)
    even = categorical_td_loss(logits_tm1, ATOMS, r, d, logits_t, ATOMS, evenly_spaced=True)
    torch.testing.assert_close(even, general, atol=1e-6, rtol=0.0)


def test_even_projection_propagates_nan():
    """A NaN source makes the projection NaN (so the learner's divergence check fires) rather
    than an out-of-range index."""
    out = categorical_l2_project_even(torch.tensor([[float("nan"), 1.0]]), torch.tensor([[0.5, 0.5]]), ATOMS)
    assert torch.isnan(out).any()
