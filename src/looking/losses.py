"""Losses as pure functions of tensors: categorical projection, distributional TD, DPG.

Shapes use ``...`` for any leading batch, time or sensor axes; ``K`` is the number of
atoms. The formulation follows C51 / D4PG (Bellemare et al. 2017; Barth-Maron et al.
2018) as written in rlax (``categorical_l2_project``, ``categorical_td_learning``).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def categorical_l2_project(z_p: torch.Tensor, probs: torch.Tensor, z_q: torch.Tensor) -> torch.Tensor:
    """Project the distribution (z_p, probs) onto the support z_q (Cramér / L2 projection).

    Each source atom's mass is split between the two target atoms around it, in
    proportion to its distance from them; mass outside [z_q[0], z_q[-1]] goes to the
    end atoms.

    Args:
        z_p: [..., Kp] source atom locations (e.g. r + discount * atoms), any order.
        probs: [..., Kp] source probabilities.
        z_q: [..., Kq] target support, increasing along the last axis; broadcastable
            against z_p's leading axes (one support per sensor, say).

    Returns:
        [..., Kq] projected probabilities.
    """
    z_q = z_q.to(z_p.dtype)
    d_pos = torch.roll(z_q, shifts=-1, dims=-1) - z_q  # gap to the next atom (negative at the end)
    d_neg = z_q - torch.roll(z_q, shifts=1, dims=-1)  # gap to the previous atom (negative at the start)
    inv_pos = torch.where(d_pos > 0, 1.0 / torch.where(d_pos > 0, d_pos, torch.ones_like(d_pos)), torch.zeros_like(d_pos))
    inv_neg = torch.where(d_neg > 0, 1.0 / torch.where(d_neg > 0, d_neg, torch.ones_like(d_neg)), torch.zeros_like(d_neg))
    lo, hi = z_q[..., :1], z_q[..., -1:]
    z_p = torch.minimum(torch.maximum(z_p, lo), hi)[..., None, :]  # [..., 1, Kp]
    delta = z_p - z_q[..., :, None]  # [..., Kq, Kp]
    above = delta >= 0
    delta_hat = torch.where(above, delta * inv_pos[..., :, None], -delta * inv_neg[..., :, None])
    weight = torch.clamp(1.0 - delta_hat, 0.0, 1.0)
    return (weight * probs[..., None, :]).sum(dim=-1)


def categorical_l2_project_even(z_p: torch.Tensor, probs: torch.Tensor, z_q: torch.Tensor) -> torch.Tensor:
    """:func:`categorical_l2_project` for a target support evenly spaced along its last axis.

    The same projection (each source atom's mass split between its two neighbouring target
    atoms), computed as C51's algorithm 1 does: each source atom finds its neighbours by
    arithmetic and adds its two shares with ``scatter_add``. That takes O(Kp) memory and
    time per distribution where the general form builds a [Kq, Kp] weight matrix, which
    for the predictor (51 atoms, 640 distributions a cpu-paper batch) was about a third of its
    update's time on a CPU. Equal to
    the general form up to float rounding (tests/test_losses.py). The caller vouches for
    the even spacing (``uniform_support`` and ``sensor_supports`` build such supports);
    it is not checked here, since a check would cost a device-to-host sync per call.

    Args and returns as :func:`categorical_l2_project`.
    """
    z_q = z_q.to(z_p.dtype)
    kq = z_q.shape[-1]
    lo, hi = z_q[..., :1], z_q[..., -1:]
    if kq == 1:
        return probs.sum(dim=-1, keepdim=True) * torch.ones_like(lo)
    # b: the source atom's position in units of the target spacing, in [0, Kq - 1].
    b = ((torch.minimum(torch.maximum(z_p, lo), hi) - lo) * ((kq - 1) / (hi - lo))).clamp_(0.0, kq - 1)
    lower = b.floor().clamp_(max=kq - 2)  # the pair (lower, lower + 1) brackets b, also at the top end
    share_upper = b - lower
    probs = probs.expand_as(b)
    out = torch.zeros((*b.shape[:-1], kq), dtype=probs.dtype, device=probs.device)
    # A NaN source (a diverged network or reading) indexes atom 0 and carries its NaN into
    # the shares, so the loss turns NaN as in the general form and the learner stops.
    index = torch.nan_to_num(lower, nan=0.0).long()
    out.scatter_add_(-1, index, probs * (1.0 - share_upper))
    out.scatter_add_(-1, index + 1, probs * share_upper)
    return out


def categorical_td_target(
    r_t: torch.Tensor,
    discount_t: torch.Tensor,
    logits_t: torch.Tensor,
    atoms_t: torch.Tensor,
    atoms_tm1: torch.Tensor,
    evenly_spaced: bool = False,
) -> torch.Tensor:
    """The projected target distribution of r_t + discount_t * Z_t on atoms_tm1 (no gradient).

    Args:
        r_t: [...] rewards (or sensor readings, for the predictor).
        discount_t: [...] discounts.
        logits_t: [..., K] logits of the bootstrap distribution.
        atoms_t: [..., K] or [K] its support.
        atoms_tm1: [..., K] or [K] the support to project onto.
        evenly_spaced: atoms_tm1 is evenly spaced along its last axis, so the projection
            can take the O(K) form (:func:`categorical_l2_project_even`).
    """
    project = categorical_l2_project_even if evenly_spaced else categorical_l2_project
    with torch.no_grad():
        z = r_t[..., None] + discount_t[..., None] * atoms_t
        return project(z, torch.softmax(logits_t, dim=-1), atoms_tm1)


def categorical_td_loss(
    logits_tm1: torch.Tensor,
    atoms_tm1: torch.Tensor,
    r_t: torch.Tensor,
    discount_t: torch.Tensor,
    logits_t: torch.Tensor,
    atoms_t: torch.Tensor,
    evenly_spaced: bool = False,
    return_target: bool = False,
) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
    """Distributional TD loss: the cross-entropy of softmax(logits_tm1) against the projection
    of r_t + discount_t * atoms_t (probabilities softmax(logits_t)) onto atoms_tm1, which
    carries no gradient. The one TD loss of this package: the predictor's update, the learned
    reward, evaluation's L and the critic all compute it here.

    ``evenly_spaced``: as :func:`categorical_td_target`. Returns the per-element loss [...],
    and with ``return_target`` also the projected target [..., K] (for its entropy: KL).
    """
    target = categorical_td_target(r_t, discount_t, logits_t, atoms_t, atoms_tm1, evenly_spaced)
    loss = -(target * F.log_softmax(logits_tm1, dim=-1)).sum(dim=-1)
    return (loss, target) if return_target else loss


def categorical_kl(target: torch.Tensor, logits: torch.Tensor) -> torch.Tensor:
    """KL(target || softmax(logits)) over the last axis: cross-entropy minus the target's entropy.

    0 for a perfect prediction. Reported beside the paper's L (the cross-entropy that
    :func:`categorical_td_loss` returns) as ``*_KL``: figure 4's caption calls L a KL, but
    Table 1's values are cross-entropies (docs/learning.md).
    """
    return -(target * F.log_softmax(logits, dim=-1)).sum(dim=-1) - entropy(target)


def entropy(probs: torch.Tensor) -> torch.Tensor:
    """Shannon entropy over the last axis (0 log 0 = 0); [...]."""
    safe = torch.where(probs > 0, probs, torch.ones_like(probs))
    return -(probs * torch.log(safe)).sum(dim=-1)


def categorical_mean(logits: torch.Tensor, atoms: torch.Tensor) -> torch.Tensor:
    """Expected value of the distribution softmax(logits) on atoms; [...]."""
    return (torch.softmax(logits, dim=-1) * atoms).sum(dim=-1)


def dpg_loss(q_mean: torch.Tensor) -> torch.Tensor:
    """Deterministic policy gradient loss: minus the critic's mean value of the policy's action.

    ``q_mean`` must be computed as critic(features, policy(features)) with the critic's
    parameters excluded from the optimizer step (see the learner), so the gradient only
    moves the policy. Returns [...].
    """
    return -q_mean


def uniform_support(v_min: float, v_max: float, num_atoms: int) -> torch.Tensor:
    """[K] atoms evenly spanning [v_min, v_max]."""
    return torch.linspace(v_min, v_max, num_atoms)


def sensor_supports(bounds: torch.Tensor, gamma_pred: float, num_atoms: int) -> torch.Tensor:
    """[S, K] supports of the sensors' discounted sums: [s_min, s_max] / (1 - gamma_pred)."""
    scale = 1.0 / (1.0 - gamma_pred)
    lo, hi = bounds[:, 0] * scale, bounds[:, 1] * scale
    steps = torch.linspace(0.0, 1.0, num_atoms, dtype=bounds.dtype)
    return lo[:, None] + (hi - lo)[:, None] * steps[None, :]
