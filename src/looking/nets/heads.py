"""The predictor, policy and critic networks (paper 3.3, 3.3.1, 4.1)."""

from __future__ import annotations

import torch
from torch import nn

from looking.nets.impala import ImpalaTorso


def mlp(in_features: int, hidden: tuple[int, ...], out_features: int) -> nn.Sequential:
    """Linear-ReLU stack ending in a plain linear layer."""
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(in_features, h), nn.ReLU()]
        in_features = h
    layers.append(nn.Linear(in_features, out_features))
    return nn.Sequential(*layers)


class Predictor(nn.Module):
    """Pixels to one categorical return distribution per sensor; shares nothing with the agent.

    forward: x [B, C, H, W] -> logits [B, S, K].
    """

    def __init__(
        self,
        in_channels: int,
        resolution: int,
        num_sensors: int,
        num_atoms: int,
        torso_channels: tuple[int, ...],
        hidden: tuple[int, ...],
        torso_blocks: int = 2,
    ) -> None:
        super().__init__()
        self.torso = ImpalaTorso(in_channels, resolution, torso_channels, torso_blocks)
        self.head = mlp(self.torso.out_features, hidden, num_sensors * num_atoms)
        self.num_sensors, self.num_atoms = num_sensors, num_atoms

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.torso(x)).view(-1, self.num_sensors, self.num_atoms)


#: Half-width of the uniform init of the policy's output layer (DDPG's, Lillicrap et al. 2016).
POLICY_OUT_INIT = 3e-3


class PolicyHead(nn.Module):
    """[features, one-hot target] -> tanh-bounded action [B, 4].

    The output layer starts near zero (weights U[-3e-3, 3e-3], bias 0, as in DDPG), so an
    untrained policy holds the camera almost still: with PyTorch's default init the small
    CPU networks output |a| up to 0.15, which turns the yaw by 1.7 rad over an episode and
    would make the Random baseline (the untrained agent) sweep the view instead of keeping it.
    """

    def __init__(self, in_features: int, num_targets: int, hidden: tuple[int, ...], action_dim: int = 4) -> None:
        super().__init__()
        self.net = mlp(in_features + num_targets, hidden, action_dim)
        out = self.net[-1]
        nn.init.uniform_(out.weight, -POLICY_OUT_INIT, POLICY_OUT_INIT)
        nn.init.zeros_(out.bias)

    def forward(self, features: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.preactivation(features, target))

    def preactivation(self, features: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """The action before its tanh, [B, 4]."""
        return self.net(torch.cat([features, target], dim=-1))


class CriticHead(nn.Module):
    """[features, one-hot target, action] -> logits [B, K] over the return support."""

    def __init__(self, in_features: int, num_targets: int, hidden: tuple[int, ...], num_atoms: int, action_dim: int = 4) -> None:
        super().__init__()
        self.net = mlp(in_features + num_targets + action_dim, hidden, num_atoms)

    def forward(self, features: torch.Tensor, target: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([features, target, action], dim=-1))


class Agent(nn.Module):
    """Policy and critic on one shared IMPALA torso (paper 3.3.1).

    Which loss trains the torso is the learner's choice (the critic's; see learner.py).
    """

    def __init__(
        self,
        in_channels: int,
        resolution: int,
        num_targets: int,
        num_atoms: int,
        torso_channels: tuple[int, ...],
        policy_hidden: tuple[int, ...],
        critic_hidden: tuple[int, ...],
        torso_blocks: int = 2,
    ) -> None:
        super().__init__()
        self.torso = ImpalaTorso(in_channels, resolution, torso_channels, torso_blocks)
        self.policy = PolicyHead(self.torso.out_features, num_targets, policy_hidden)
        self.critic = CriticHead(self.torso.out_features, num_targets, critic_hidden, num_atoms)

    def act(self, x: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """Deterministic action for input x [B, C, H, W] and one-hot target [B, T]."""
        return self.policy(self.torso(x), target)
