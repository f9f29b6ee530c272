"""The learned reward (paper section 3.3.1): minus the predictor's error on the target sensor.

r_t = -L^{i*}_{t+1}, the distributional TD loss of the episode's target sensor i* at the view
the action a_t led to, computed by the current predictor with no gradient into it. L is the
categorical TD cross-entropy (nats), the unit of the paper's eq. 3 and Table 1.
"""

from __future__ import annotations

import math

import torch


def learned_reward(
    td_at_target: torch.Tensor, reward_bound: float, contrast: torch.Tensor | None = None, num_atoms: int | None = None
) -> torch.Tensor:
    """Rewards -L, clipped to [-reward_bound, 0].

    Args:
        td_at_target: [..., n] the predictor's TD losses L at x_{t+1} .. x_{t+n} on each
            row's target sensor (no gradient).
        reward_bound: the largest |reward| (``AgentConfig.reward_bound``).
        contrast: [...] optional factor c per row (``AgentConfig.reward_contrast``): the reward
            becomes -ln K + c (r + ln K), its contrast between views stretched about a
            uniform guess's reward -ln K (an offset would not change DPG's action gradient).
        num_atoms: K, the predictor's atoms (needed with ``contrast``).

    Returns:
        [..., n] rewards r_t .. r_{t+n-1}.
    """
    rewards = -td_at_target.clamp(max=reward_bound)
    if contrast is not None:
        centre = -math.log(num_atoms)
        rewards = (centre + contrast.unsqueeze(-1) * (rewards - centre)).clamp(-reward_bound, 0.0)
    return rewards


def default_reward_bound(num_atoms: int) -> float:
    """Largest |reward| the critic's support is sized for: 1.5 ln K. A uniform prediction
    scores ln K and a prior-level (Blind) one about 0.97 ln K on the joints, so per-step
    rewards lie in about [-1.2 ln K, 0] and the clip only cuts confidently wrong predictions."""
    return 1.5 * math.log(num_atoms)
