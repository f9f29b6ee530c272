"""One update of predictor, critic and policy from one replay batch (paper section 3.4).

Time indexing. A sampled window starts at step t of an episode. x_j = (f_{j-1}, f_j) is
the observation at step j (two consecutive frames), s_j the sensor reading taken with
f_j, a_t the action chosen from x_t. With gamma_pred the predictor's discount:

- Predictor. Z^i(x_j) is the predicted distribution of y^i_j = sum_k gamma_pred^k
  s^i_{j+k+1}. Its TD loss at x_j bootstraps from the same predictor at x_{j+1}:
  L^i_j = CE(proj(s^i_{j+1} + gamma_pred Z^i(x_{j+1})), Z^i(x_j)). The window trains it
  at every position j = t .. t+n, and the predictor loss is the sum over sensors.
- Learned reward. The prediction error L on the episode's target sensor i* at the view the
  action led to: r_t = -L^{i*}_{t+1}, evaluated with the current predictor and no gradient
  into it. L is the distributional TD loss value above (a cross-entropy, the paper's eq. 3
  and Table 1 unit), or with ``AgentConfig.reward="kl"`` that minus the target's entropy.
  It needs x_{t+1}, x_{t+2} and s_{t+2}.
- Critic. Distributional n-step TD: target r_t + gamma r_{t+1} + ... + gamma^{n-1}
  r_{t+n-1} + gamma^n Z_target(x_{t+n}, pi_target(x_{t+n})). Episodes end by time limit
  only, so there is no terminal state: it always bootstraps.
- Policy. Deterministic policy gradient through the critic's mean.

So a window needs frames f_{t-1} .. f_{t+n+1} and sensors s_t .. s_{t+n+1} (replay.py).

The shared agent torso is trained by the critic loss only (as Acme's D4PG does); the
policy sees its features detached, and the policy loss moves only the policy head.
"""

from __future__ import annotations

import copy
import logging
import math
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch
from torch import nn

from looking.augment import random_shift
from looking.config import RunConfig
from looking.losses import (
    categorical_mean,
    categorical_td_loss,
    categorical_td_target,
    default_reward_bound,
    dpg_loss,
    entropy,
    sensor_supports,
    uniform_support,
)
from looking.nets.heads import Agent, Predictor
from looking.nets.impala import frames_to_input
from looking.replay import Batch

log = logging.getLogger(__name__)


class TrainingDiverged(FloatingPointError):
    """A loss became NaN or infinite; the run stops and keeps its last good checkpoint."""


@dataclass(frozen=True)
class Supports:
    """The fixed supports and discounts every loss uses (both supports evenly spaced,
    which the O(K) projection relies on)."""

    gamma_pred: float
    sensor_atoms: torch.Tensor  # [S, K]
    critic_atoms: torch.Tensor  # [Kc]
    reward_bound: float
    gamma: float
    n_step: int


def make_supports(cfg: RunConfig, sensor_bounds: np.ndarray) -> Supports:
    """Supports for a run: sensors span [s_min, s_max] / (1 - gamma_pred), the critic
    [v_min, v_max] with v_min = -reward_bound / (1 - gamma) unless given."""
    gamma_pred = cfg.predictor.gamma_pred(cfg.env.control_dt)
    bound = cfg.agent.reward_bound or default_reward_bound(cfg.predictor.num_atoms, cfg.agent.reward)
    v_min = cfg.agent.v_min if cfg.agent.v_min is not None else -bound / (1.0 - cfg.agent.gamma)
    return Supports(
        gamma_pred=gamma_pred,
        sensor_atoms=sensor_supports(torch.as_tensor(sensor_bounds, dtype=torch.float32), gamma_pred, cfg.predictor.num_atoms),
        critic_atoms=uniform_support(v_min, cfg.agent.v_max, cfg.agent.num_atoms),
        reward_bound=bound,
        gamma=cfg.agent.gamma,
        n_step=cfg.agent.n_step,
    )


def build_networks(cfg: RunConfig) -> tuple[Predictor, Agent]:
    """The predictor and the agent for ``cfg`` (fresh weights from torch's RNG)."""
    n, res = cfg.env.camera.scales, cfg.env.camera.resolution
    in_channels = 2 * n * 3
    num_sensors = len(cfg.env.target_sensors)
    predictor = Predictor(in_channels, res, num_sensors, cfg.predictor.num_atoms, cfg.predictor.torso_channels, cfg.predictor.mlp, cfg.predictor.torso_blocks)
    agent = Agent(in_channels, res, num_sensors, cfg.agent.num_atoms, cfg.agent.torso_channels, cfg.agent.policy_mlp, cfg.agent.critic_mlp, cfg.agent.torso_blocks)
    return predictor, agent


class PredictionErrors(NamedTuple):
    """Prediction errors of every sensor along a sequence, [P - 1, S] each.

    ``L``: the distributional TD loss value, the cross-entropy of the prediction against
    its projected TD target (the paper's L, in nats; Table 1). ``KL``: the same minus the
    target's entropy (0 for a perfect prediction; figure 4's caption calls L a KL).
    """

    L: torch.Tensor
    KL: torch.Tensor

    @classmethod
    def of(cls, ce: torch.Tensor, target: torch.Tensor) -> PredictionErrors:
        """Both errors from the TD cross-entropy [...] and the projected target [..., K] (no gradient)."""
        ce = ce.detach()
        return cls(L=ce, KL=ce - entropy(target))


def prediction_errors(predictor: nn.Module, x: torch.Tensor, sensors_next: torch.Tensor, sup: Supports) -> PredictionErrors:
    """Prediction errors L^i_j and KL^i_j of every sensor along a sequence, no gradient.

    Args:
        x: [P, C, H, W] observations x_0 .. x_{P-1} of one episode (or any sequence).
        sensors_next: [P - 1, S] readings s_1 .. s_{P-1}.

    Returns:
        [P - 1, S] each: the errors at j = 0 .. P-2.
    """
    with torch.no_grad():
        logits = predictor(x).float()
        atoms = sup.sensor_atoms.to(logits.device)
        discount = torch.full_like(sensors_next, sup.gamma_pred)
        target = categorical_td_target(sensors_next, discount, logits[1:], atoms, atoms, evenly_spaced=True)
        return PredictionErrors.of(-(target * torch.log_softmax(logits[:-1], dim=-1)).sum(dim=-1), target)


def clip_grads(params: object, max_norm: float | None) -> float:
    """Clip the gradient norm of ``params`` to ``max_norm`` (None: only measure); returns the norm."""
    params = [p for p in params if p.grad is not None]
    if not params:
        return 0.0
    if max_norm is None:
        return float(torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(p.grad) for p in params])))
    return float(torch.nn.utils.clip_grad_norm_(params, max_norm))


def adam(params: object, lr: float) -> torch.optim.Adam:
    """Adam over ``params`` with the multi-tensor (``foreach``) loop. Why not torch's CPU
    default, the per-tensor loop: at the demo's sizes (34 to 42 small tensors) that loop's
    Python overhead is most of an optimizer step, and the multi-tensor one takes about 2/3 of
    its time with the same parameters bit for bit (docs/benchmarks.md, "Adam's loop")."""
    return torch.optim.Adam(params, lr=lr, foreach=True)


@torch.no_grad()
def polyak_(average: nn.Module, online: nn.Module, rate: float) -> None:
    """Move every parameter of ``average`` toward ``online``'s by ``rate`` (in place):
    ``average <- average + rate * (online - average)``, Polyak averaging. The D4PG targets
    and the evaluation-only weight average (``AgentConfig.eval_ema_rate``) both move so."""
    for p_avg, p in zip(average.parameters(), online.parameters()):
        p_avg.lerp_(p, rate)


class D4PG:
    """The camera agent's learner: distributional critic, DPG policy, Polyak targets.

    Independent of where rewards come from (the Learner feeds it the predictor's), so it
    can be tested on a toy problem. The shared torso is trained by the critic loss only.

    Args:
        agent: the online agent network; its target copy is made here.
        critic_atoms: [Kc] support of the critic.
        lr_policy, lr_critic, tau, grad_clip, preact_penalty: see AgentConfig.
        fused: one torso forward per batch for online and for target networks; False
            recomputes the torso for every head and projects the critic's target
            through the general [K, K] form (the plain version).
        even_projection: the critic's O(K) projection (None: as ``fused``).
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
        fused: bool = True,
        bf16: bool = False,
        even_projection: bool | None = None,
    ) -> None:
        self.agent = agent
        self.even_projection = fused if even_projection is None else even_projection
        self.preact_penalty = preact_penalty
        self.bf16 = bf16
        self.agent_target = copy.deepcopy(agent).requires_grad_(False)
        self.critic_atoms = critic_atoms
        self.tau, self.grad_clip, self.fused = tau, grad_clip, fused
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
        action_penalty: float = 0.0,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Critic loss, policy loss and the critic's logits at (x_t, a_t).

        The critic's target is proj(n_step_return + bootstrap_discount * Z_target(x_tn,
        pi_target(x_tn))); the policy loss is -mean Q(x_t, pi(x_t)) on detached features,
        plus ``preact_penalty`` times the mean squared pre-tanh action and ``action_penalty``
        times the mean squared action (AgentConfig.action_penalty).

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
            logits_q = agent.critic(rows(features), onehot, action)
            with torch.no_grad():
                if self.fused:
                    feat_tn = rows(target.torso(x_tn))
                    a_tn = target.policy(feat_tn, onehot)
                    logits_q_tn = target.critic(feat_tn, onehot, a_tn)
                else:  # plain: every network computes its own torso
                    a_tn = target.policy(rows(target.torso(x_tn)), onehot)
                    logits_q_tn = target.critic(rows(target.torso(x_tn)), onehot, a_tn)
            policy_features = rows(features.detach() if self.fused else agent.torso(x_t).detach())
            preact = agent.policy.preactivation(policy_features, onehot).float()
            action_pi = torch.tanh(preact)
            logits_q_pi = agent.critic(policy_features, onehot, action_pi)
        atoms = self.critic_atoms
        logits_q = logits_q.float()
        critic_loss = categorical_td_loss(
            logits_q, atoms, n_step_return, bootstrap_discount, logits_q_tn.float(), atoms, evenly_spaced=self.even_projection
        ).mean()
        q_pi = categorical_mean(logits_q_pi.float(), atoms)
        policy_loss = dpg_loss(q_pi).mean() + self.preact_penalty * preact.square().mean()
        if action_penalty:
            policy_loss = policy_loss + action_penalty * action_pi.float().square().mean()
        return critic_loss, policy_loss, logits_q

    def apply(self, critic_loss: torch.Tensor, policy_loss: torch.Tensor, train_policy: bool = True) -> tuple[float, float]:
        """Gradient steps: the critic loss moves torso and critic, the policy loss only the
        policy head (not at all when ``train_policy`` is False: its weights and Adam state
        stay as they are); then the targets move. Returns the two gradient norms."""
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        critic_norm = clip_grads(self.critic_params, self.grad_clip)
        policy_norm = 0.0
        # (the policy's gradient is taken before the critic steps: it flows through the
        # critic's weights, which the step changes in place)
        if train_policy:
            policy_grads = torch.autograd.grad(policy_loss, self.policy_params)  # never into the critic
            for p, g in zip(self.policy_params, policy_grads):
                p.grad = g
            policy_norm = clip_grads(self.policy_params, self.grad_clip)
        self.critic_opt.step()
        if train_policy:
            self.policy_opt.step()
        polyak_(self.agent_target, self.agent, self.tau)
        return critic_norm, policy_norm


class Learner:
    """Owns the networks, their targets and optimizers; :meth:`step` is one update.

    Args:
        cfg: the run configuration.
        sensor_bounds: [S, 2] bounds of the configured sensors.
        device: torch device.
        fused: compute each torso once per batch (all predictor positions in one
            forward, one online agent torso for critic and policy, one target torso),
            feed convolutions channels-last and project distributions in O(K)
            (the supports are evenly spaced). False gives the plain version that
            ``looking bench learner`` compares against.
        even_projection: the O(K) projection (None: as ``fused``); the general [K, K]
            form gives the same targets to float rounding (``looking bench learner``
            times the two).
    """

    def __init__(
        self,
        cfg: RunConfig,
        sensor_bounds: np.ndarray,
        device: torch.device | str = "cpu",
        fused: bool = True,
        even_projection: bool | None = None,
    ) -> None:
        self.cfg = cfg
        self.device = torch.device(device)
        self.fused = fused
        self.even_projection = fused if even_projection is None else even_projection
        self.sup = make_supports(cfg, sensor_bounds)
        self.sensor_atoms = self.sup.sensor_atoms.to(self.device)
        self.critic_atoms = self.sup.critic_atoms.to(self.device)
        self.predictor, self.agent = (m.to(self.device) for m in build_networks(cfg))
        if fused:
            self.predictor.to(memory_format=torch.channels_last)
            self.agent.to(memory_format=torch.channels_last)
        a = cfg.agent
        self.bf16 = cfg.precision == "bf16"
        if self.bf16 and self.device.type == "cpu":
            from looking.machine import machine

            if not machine()["cpu_bf16"]:
                log.warning(
                    "precision=bf16 on a CPU without bf16 units (no AVX512-BF16 or AMX in /proc/cpuinfo): torch "
                    "emulates it, about 3x slower than fp32 here (docs/benchmarks.md); use --precision fp32"
                )
        self.d4pg = D4PG(
            self.agent,
            self.critic_atoms,
            a.policy_lr,
            a.critic_lr,
            a.target_tau,
            a.grad_clip,
            a.preact_penalty,
            fused=fused,
            bf16=self.bf16,
            even_projection=self.even_projection,
        )
        self.agent_target = self.d4pg.agent_target
        # Evaluation only: never acts while training, trains nothing (AgentConfig.eval_ema_rate).
        self.agent_ema = None if a.eval_ema_rate is None else copy.deepcopy(self.agent).requires_grad_(False)
        self.predictor_opt = adam(self.predictor.parameters(), cfg.predictor.learning_rate)
        self.updates = 0
        self.sensor_names = cfg.env.target_sensors
        self.reward_kind = cfg.agent.reward
        # AgentConfig.reward_contrast: factors c_i per target about a uniform guess's reward.
        contrast = cfg.agent.reward_contrast
        self.reward_contrast = torch.tensor(contrast, dtype=torch.float32, device=self.device) if contrast else None
        self.reward_centre = -math.log(cfg.predictor.num_atoms)
        if cfg.compile:
            # In place (nn.Module.compile), so state_dict keys and checkpoints are unchanged.
            for module in (self.predictor, self.agent.torso, self.agent_target.torso):
                module.compile()

    # -- one update -----------------------------------------------------------------

    def _window(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Device tensors of a batch: frames [B, n+3, N, H, W, 3] uint8 (f_{t-1} .. f_{t+n+1}),
        sensors [B, P, S] (s_t .. s_{t+n+1}), actions [B, 4], target indices [B]."""
        dev = self.device
        with warnings.catch_warnings():  # batches from Ray are read-only views; nothing here writes to them
            warnings.simplefilter("ignore", UserWarning)
            frames = torch.as_tensor(batch.frames).to(dev, non_blocking=True)  # numpy or a DeviceReplay's tensors
        sensors = torch.as_tensor(batch.sensors).to(dev)
        return frames, sensors, torch.as_tensor(batch.actions).to(dev), torch.as_tensor(batch.target).to(dev)

    def _pairs(self, frames: torch.Tensor, shift: int = 0, scales: str = "all") -> torch.Tensor:
        """Inputs x [B, P, C, H, W] for x_t .. x_{t+n+1} from a window's frames, after a random
        shift of up to ``shift`` pixels per window (0: none) of ``scales`` (all or widest)."""
        frames = random_shift(frames, shift, scales=scales)
        bsz, positions = frames.shape[0], frames.shape[1] - 1
        # x_j = (f_{j-1}, f_j): a sliding pair over the window's frames.
        pairs = frames.unfold(1, 2, 1).permute(0, 1, 6, 2, 3, 4, 5)  # [B, P, 2, N, H, W, 3]
        return self._inputs(pairs.reshape(bsz * positions, *pairs.shape[2:])).view(bsz, positions, *self._in_shape(pairs))

    def _predictor_terms(
        self, logits: torch.Tensor, sensors: torch.Tensor, target_idx: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, PredictionErrors]:
        """Predictor loss, learned rewards [B, n] and the errors [B, P-1, S] from logits [B, P, S, K].

        ``target_idx`` [R]: the sensor whose error rewards each row; R = B * S with
        transition-major rows (b, i) for target relabelling, rewards then [B * S, n]."""
        sup, n = self.sup, self.sup.n_step
        bsz, positions = logits.shape[:2]
        # 1. Predictor: TD losses at x_t .. x_{t+n}, each bootstrapping from the next position.
        #    (categorical_td_loss, with the projected target computed once and reused below)
        s_next = sensors[:, 1:]  # s_{t+1} .. s_{t+n+1}: [B, P-1, S]
        discount = torch.full_like(s_next, sup.gamma_pred)
        target_dist = categorical_td_target(
            s_next, discount, logits[:, 1:], self.sensor_atoms, self.sensor_atoms, evenly_spaced=self.even_projection
        )
        td = -(target_dist * torch.log_softmax(logits[:, :-1], dim=-1)).sum(dim=-1)  # [B, P-1, S]
        predictor_loss = td.mean(dim=(0, 1)).sum()
        # 2. Learned reward r_{t+i} = -L^{target}_{t+i+1}, i = 0 .. n-1, no gradient. L is the
        #    TD loss value itself (cross-entropy), or for reward="kl" minus the target's entropy.
        with torch.no_grad():
            errors = PredictionErrors.of(td, target_dist)  # [B, P-1, S]
            chosen = errors.L if self.reward_kind == "ce" else errors.KL
            per_row = target_idx.view(bsz, -1)  # [B, copies]
            at_target = chosen.transpose(1, 2).gather(1, per_row.unsqueeze(2).expand(-1, -1, positions - 1))  # [B, copies, P-1]
            rewards = -at_target[:, :, 1 : n + 1].reshape(-1, n).clamp(max=sup.reward_bound)  # [B * copies, n]
            if self.reward_contrast is not None:  # r' = centre + c_i (r - centre), per row's target
                factor = self.reward_contrast[per_row.reshape(-1)].unsqueeze(1)
                rewards = (self.reward_centre + factor * (rewards - self.reward_centre)).clamp(-sup.reward_bound, 0.0)
        return predictor_loss, rewards, errors

    def _error_metrics(self, errors: PredictionErrors) -> dict[str, float]:
        """Per-sensor batch means of L and KL at x_t (one device-to-host copy)."""
        per_l, per_kl = torch.stack([errors.L[:, 0].mean(dim=0), errors.KL[:, 0].mean(dim=0)]).tolist()
        metrics = {f"predictor_L/{name}": v for name, v in zip(self.sensor_names, per_l)}
        metrics.update({f"predictor_KL/{name}": v for name, v in zip(self.sensor_names, per_kl)})
        return metrics

    def rewards(self, batch: Batch) -> torch.Tensor:
        """The learned rewards r_t .. r_{t+n-1} of a batch, [B, n], as :meth:`step` computes them."""
        with torch.no_grad():
            frames, sensors, _, target_idx = self._window(batch)
            return self._predictor_terms(self._predict(self._pairs(frames)), sensors, target_idx)[1]

    def predictor_step(self, batch: Batch, counted: bool = True) -> dict[str, float]:
        """An update of the predictor alone (the Blind and Oracle baselines, fixed-camera
        studies). ``counted`` False leaves :attr:`updates` as it is: a joint run's extra
        predictor updates (``PredictorConfig.extra_updates``), which must not move the
        schedules that count joint updates (policy start, logging, weight publishing)."""
        frames, sensors, _, target_idx = self._window(batch)
        x = self._pairs(frames, self.cfg.predictor.augment_shift, self.cfg.predictor.augment_scales)
        predictor_loss, _, errors = self._predictor_terms(self._predict(x), sensors, target_idx)
        if not torch.isfinite(predictor_loss):
            raise TrainingDiverged(f"predictor_loss became {predictor_loss.item()} at update {self.updates}")
        self.predictor_opt.zero_grad(set_to_none=True)
        predictor_loss.backward()
        clip_grads(self.predictor.parameters(), self.cfg.agent.grad_clip)
        self.predictor_opt.step()
        if counted:
            self.updates += 1
        return {"predictor_loss": float(predictor_loss.detach()), **self._error_metrics(errors)}

    @property
    def agent_learns(self) -> bool:
        """Whether an update can change the agent (False for the Random and Geometric
        baselines, whose policy and critic learning rates are 0)."""
        return self.cfg.agent.policy_lr > 0 or self.cfg.agent.critic_lr > 0

    def step(self, batch: Batch) -> dict[str, float]:
        """One update of all three networks; returns scalar metrics. When the agent cannot
        learn (:attr:`agent_learns` False), only the predictor's update is computed: Adam at
        rate 0 leaves the agent and its targets as they are, so this is the same training
        at about two thirds of the update's time (measured: 0.63 and 0.67 for the
        conventional and foveal camera at cpu-demo sizes; not bit for bit: the agent's random shifts are not
        drawn), and the metrics have no agent losses."""
        if not self.agent_learns:
            return self.predictor_step(batch)
        dev, sup, n = self.device, self.sup, self.sup.n_step
        frames, sensors, action, target_idx = self._window(batch)
        bsz, num_sensors = frames.shape[0], len(self.sensor_names)
        # Relabelling: every transition once per target sensor, rows (b, i) transition-major;
        # otherwise once, for its episode's target.
        copies = num_sensors if self.cfg.agent.relabel_targets else 1
        row_target = torch.arange(num_sensors, device=dev).repeat(bsz) if copies > 1 else target_idx
        onehot = nn.functional.one_hot(row_target, num_sensors).float()
        # Inputs; with augmentation the predictor and the agent see independently shifted
        # copies of the window (the rewards come from the predictor's shifted forward).
        shift_pred, shift_agent = self.cfg.predictor.augment_shift, self.cfg.agent.augment_shift
        x_pred = self._pairs(frames, shift_pred, self.cfg.predictor.augment_scales)
        x = x_pred if shift_pred == shift_agent == 0 else self._pairs(frames, shift_agent, self.cfg.agent.augment_scales)

        # 1-2. Predictor loss and the learned rewards, from one forward over every position.
        predictor_loss, rewards, errors = self._predictor_terms(self._predict(x_pred), sensors, row_target)
        with torch.no_grad():
            powers = sup.gamma ** torch.arange(n, device=dev, dtype=torch.float32)
            n_step_return = (rewards * powers).sum(dim=1)
            bootstrap_discount = torch.full((bsz * copies,), sup.gamma**n, device=dev)

        # 3-4. Critic on (x_t, a_t) against the target networks at x_{t+n}; DPG for the policy.
        a = self.cfg.agent
        in_window = a.action_penalty_start_updates <= self.updates and (a.action_penalty_stop_updates is None or self.updates < a.action_penalty_stop_updates)
        action_penalty = a.action_penalty if in_window else 0.0
        critic_loss, policy_loss, logits_q = self.d4pg.losses(
            x[:, 0], x[:, n], onehot, action, n_step_return, bootstrap_discount, copies=copies, action_penalty=action_penalty
        )

        losses = {"predictor_loss": predictor_loss, "critic_loss": critic_loss, "policy_loss": policy_loss}
        for name, value in losses.items():
            if not torch.isfinite(value):
                raise TrainingDiverged(
                    f"{name} became {value.item()} at update {self.updates}; the run stops and keeps its last good checkpoint"
                )

        # 5. Gradient steps; each loss moves only its own parameters.
        self.predictor_opt.zero_grad(set_to_none=True)
        predictor_loss.backward()
        pred_norm = clip_grads(self.predictor.parameters(), self.cfg.agent.grad_clip)
        self.predictor_opt.step()
        # (the policy waits AgentConfig.policy_start_updates updates for the critic to learn)
        train_policy = self.updates >= self.cfg.agent.policy_start_updates
        critic_norm, policy_norm = self.d4pg.apply(critic_loss, policy_loss, train_policy)
        if self.agent_ema is not None:
            polyak_(self.agent_ema, self.agent, self.cfg.agent.eval_ema_rate)
        self.updates += 1

        metrics = {k: float(v.detach()) for k, v in losses.items()}
        metrics.update(self._error_metrics(errors))
        metrics.update(
            q_mean=float(categorical_mean(logits_q.detach(), self.critic_atoms).mean()),
            reward_mean=float(rewards.mean()),
            grad_norm_predictor=pred_norm,
            grad_norm_critic=critic_norm,
            grad_norm_policy=policy_norm,
            policy_lag=self.updates - batch.mean_version(),
        )
        return metrics

    # -- helpers ----------------------------------------------------------------------

    @staticmethod
    def _in_shape(pairs: torch.Tensor) -> tuple[int, int, int]:
        _, _, two, n, h, w, c = pairs.shape
        return two * n * c, h, w

    def _inputs(self, pairs: torch.Tensor) -> torch.Tensor:
        return frames_to_input(pairs, channels_last=self.fused)

    def _predict(self, x: torch.Tensor) -> torch.Tensor:
        """Predictor logits at every position: [B, P, C, H, W] -> [B, P, S, K]."""
        bsz, positions = x.shape[:2]
        with torch.autocast(x.device.type, dtype=torch.bfloat16, enabled=self.bf16):
            if self.fused:
                flat = x.reshape(bsz * positions, *x.shape[2:]).contiguous(memory_format=torch.channels_last)
                logits = self.predictor(flat).view(bsz, positions, *self._logit_shape())
            else:
                logits = torch.stack([self.predictor(x[:, j]) for j in range(positions)], dim=1)
        return logits.float()  # losses and projections in fp32

    def _logit_shape(self) -> tuple[int, int]:
        return self.predictor.num_sensors, self.predictor.num_atoms

    # -- persistence ------------------------------------------------------------------

    def state_dict(self) -> dict[str, object]:
        """Everything needed to continue learning exactly."""
        return {
            "predictor": self.predictor.state_dict(),
            "agent": self.agent.state_dict(),
            "agent_target": self.agent_target.state_dict(),
            "predictor_opt": self.predictor_opt.state_dict(),
            "critic_opt": self.d4pg.critic_opt.state_dict(),
            "policy_opt": self.d4pg.policy_opt.state_dict(),
            "updates": self.updates,
            **({} if self.agent_ema is None else {"agent_ema": self.agent_ema.state_dict()}),
        }

    def load_state_dict(self, state: dict[str, object]) -> None:
        """Restore :meth:`state_dict`."""
        for name in ("predictor", "agent", "agent_target", "predictor_opt"):
            getattr(self, name).load_state_dict(state[name])
        self.d4pg.critic_opt.load_state_dict(state["critic_opt"])
        self.d4pg.policy_opt.load_state_dict(state["policy_opt"])
        self.updates = int(state["updates"])
        if self.agent_ema is not None:
            if "agent_ema" in state:
                self.agent_ema.load_state_dict(state["agent_ema"])
            else:  # a run that kept none until now: the average starts from here
                log.warning("the checkpoint keeps no weight average (eval_ema_rate); it starts from the agent's weights now")
                self.agent_ema.load_state_dict(state["agent"])
