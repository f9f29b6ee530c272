"""D4PG, the camera agent's learner (Barth-Maron et al. 2018; paper section 3.4).

A distributional critic Z(x, a) trained by the categorical n-step TD loss against Polyak
target networks, and a deterministic policy trained through the critic's mean (DPG). The
shared IMPALA torso is trained by the critic loss only, as in Acme's D4PG: the policy sees
its features detached, and the policy loss moves only the policy head.

It does not know where rewards come from (the learner feeds it the predictor's, through
:func:`looking.reward.learned_reward`), so it is tested on a toy problem
(``looking bench nstep``).
"""

from __future__ import annotations

import copy

import torch

from looking.losses import categorical_mean, categorical_td_loss, dpg_loss
from looking.nets.heads import Agent
from looking.optim import adam, clip_grads, polyak_


class D4PG:
    """Distributional critic, DPG policy and their Polyak targets, with their optimizers.

    Args:
        agent: the online agent network; its target copy is made here.
        critic_atoms: [Kc] evenly spaced support of the critic.
        lr_policy, lr_critic, tau, grad_clip, preact_penalty: see ``AgentConfig``.
        bf16: bf16 autocast of the networks (losses stay fp32).
    """

    def __init__(
        self,
        agent: Agent,
        critic_atoms: torch.Tensor,
        lr_policy: float,
        lr_critic: float,
        tau: float,
        grad_clip: float | None,
        preact_penalty: float = 0.0,
        bf16: bool = False,
    ) -> None:
        self.agent = agent
        self.agent_target = copy.deepcopy(agent).requires_grad_(False)
        self.critic_atoms = critic_atoms
        self.tau, self.grad_clip, self.preact_penalty, self.bf16 = tau, grad_clip, preact_penalty, bf16
        self.critic_params = [*agent.torso.parameters(), *agent.critic.parameters()]
        self.policy_params = list(agent.policy.parameters())
        self.critic_opt = adam(self.critic_params, lr_critic)
        self.policy_opt = adam(self.policy_params, lr_policy)

    def losses(
        self,
        x_t: torch.Tensor,
        x_tn: torch.Tensor,
        onehot: torch.Tensor,
        action: torch.Tensor,
        n_step_return: torch.Tensor,
        bootstrap_discount: torch.Tensor,
        copies: int = 1,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Critic loss, policy loss and the critic's logits at (x_t, a_t).

        The critic's target is proj(n_step_return + bootstrap_discount * Z_target(x_tn,
        pi_target(x_tn))); the policy loss is -mean Q(x_t, pi(x_t)) on detached features plus
        ``preact_penalty`` times the mean squared pre-tanh action.

        ``copies`` > 1: x_t, x_tn and action hold B transitions and onehot, n_step_return and
        bootstrap_discount B * copies rows (transition-major); each torso runs on the B
        observations once and the heads on every copy (target relabelling).
        """
        agent, target = self.agent, self.agent_target

        def rows(t: torch.Tensor) -> torch.Tensor:
            return t if copies == 1 else t.repeat_interleave(copies, dim=0)

        action = rows(action)
        with torch.autocast(x_t.device.type, dtype=torch.bfloat16, enabled=self.bf16):  # networks only
            features = agent.torso(x_t)
            logits_q_tm1 = agent.critic(rows(features), onehot, action)
            with torch.no_grad():  # one target torso forward for the target policy and critic
                feat_tn = rows(target.torso(x_tn))
                logits_q_t = target.critic(feat_tn, onehot, target.policy(feat_tn, onehot))
            policy_features = rows(features.detach())
            preact = agent.policy.preactivation(policy_features, onehot).float()
            logits_q_pi = agent.critic(policy_features, onehot, torch.tanh(preact))
        atoms = self.critic_atoms
        logits_q_tm1 = logits_q_tm1.float()
        critic_loss = categorical_td_loss(
            logits_q_tm1, atoms, n_step_return, bootstrap_discount, logits_q_t.float(), atoms, evenly_spaced=True
        ).mean()
        q_pi = categorical_mean(logits_q_pi.float(), atoms)
        policy_loss = dpg_loss(q_pi).mean() + self.preact_penalty * preact.square().mean()
        return critic_loss, policy_loss, logits_q_tm1

    def apply(self, critic_loss: torch.Tensor, policy_loss: torch.Tensor) -> tuple[float, float]:
        """Gradient steps: the critic loss moves torso and critic, the policy loss only the
        policy head; then the targets move. Returns the two gradient norms."""
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        critic_norm = clip_grads(self.critic_params, self.grad_clip)
        # The policy's gradient is taken before the critic steps: it flows through the
        # critic's weights, which the step changes in place.
        policy_grads = torch.autograd.grad(policy_loss, self.policy_params)  # never into the critic
        for p, g in zip(self.policy_params, policy_grads):
            p.grad = g
        policy_norm = clip_grads(self.policy_params, self.grad_clip)
        self.critic_opt.step()
        self.policy_opt.step()
        polyak_(self.agent_target, self.agent, self.tau)
        return critic_norm, policy_norm
