"""One update of predictor, critic and policy from one replay batch (paper section 3.4).

Time indexing. A sampled window starts at step t of an episode. x_j = (f_{j-1}, f_j) is
the observation at step j (two consecutive frames), s_j the sensor reading taken with
f_j, a_t the action chosen from x_t. With gamma_pred the predictor's discount:

- Predictor. Z^i(x_j) is the predicted distribution of y^i_j = sum_k gamma_pred^k
  s^i_{j+k+1}. Its TD loss at x_j bootstraps from the same predictor at x_{j+1}:
  L^i_j = CE(proj(s^i_{j+1} + gamma_pred Z^i(x_{j+1})), Z^i(x_j)). The window trains it
  at every position j = t .. t+n, and the predictor loss is the sum over sensors.
- Learned reward (:mod:`looking.reward`). The prediction error on the episode's target
  sensor i* at the view the action led to: r_t = -L^{i*}_{t+1}, from the same forward, with
  no gradient into the predictor. It needs x_{t+1}, x_{t+2} and s_{t+2}.
- Critic (:mod:`looking.d4pg`). Distributional n-step TD: target r_t + gamma r_{t+1} + ...
  + gamma^{n-1} r_{t+n-1} + gamma^n Z_target(x_{t+n}, pi_target(x_{t+n})). Episodes end by
  time limit only, so there is no terminal state: it always bootstraps.
- Policy. Deterministic policy gradient through the critic's mean.

So a window needs frames f_{t-1} .. f_{t+n+1} and sensors s_t .. s_{t+n+1} (replay.py).
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch
from torch import nn

from looking.augment import random_shift
from looking.config import RunConfig
from looking.d4pg import D4PG
from looking.errors import UserError
from looking.losses import categorical_mean, categorical_td_loss, entropy, sensor_supports, uniform_support
from looking.nets.heads import Agent, Predictor
from looking.nets.impala import frames_to_input
from looking.optim import adam, clip_grads, polyak_
from looking.replay import Batch
from looking.reward import default_reward_bound, learned_reward

log = logging.getLogger(__name__)


class TrainingDiverged(UserError, FloatingPointError):
    """A loss became NaN or infinite; the run stops and keeps its last good checkpoint (a
    setting to change, such as a learning rate, not a bug: one line at the command line)."""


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
    bound = cfg.agent.reward_bound or default_reward_bound(cfg.predictor.num_atoms)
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
    predictor = Predictor(in_channels, res, num_sensors, cfg.predictor.num_atoms, cfg.predictor.torso_channels, cfg.predictor.mlp)
    agent = Agent(in_channels, res, num_sensors, cfg.agent.num_atoms, cfg.agent.torso_channels, cfg.agent.policy_mlp, cfg.agent.critic_mlp)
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


def predictor_td(logits: torch.Tensor, sensors: torch.Tensor, sup: Supports) -> tuple[torch.Tensor, PredictionErrors]:
    """The predictor's TD losses along sequences of positions: L^i_j at every x_j but the last,
    each bootstrapping from the predictor at x_{j+1}.

    Args:
        logits: [..., P, S, K] predictor logits at x_0 .. x_{P-1}.
        sensors: [..., P, S] readings s_0 .. s_{P-1} (s_j taken with x_j's last frame; s_0 unused).

    Returns:
        The losses [..., P-1, S] (with gradient into ``logits[..., :-1]``) and, detached, the
        errors L and KL at j = 0 .. P-2.
    """
    atoms = sup.sensor_atoms.to(logits.device)  # (a no-op for the learner's own supports, already there)
    s_next = sensors[..., 1:, :]  # s_1 .. s_{P-1}
    discount = torch.full_like(s_next, sup.gamma_pred)
    td, target = categorical_td_loss(logits[..., :-1, :, :], atoms, s_next, discount, logits[..., 1:, :, :], atoms, True, return_target=True)
    return td, PredictionErrors.of(td, target)


def prediction_errors(predictor: nn.Module, x: torch.Tensor, sensors_next: torch.Tensor, sup: Supports) -> PredictionErrors:
    """Prediction errors L^i_j and KL^i_j of every sensor along one sequence, no gradient.

    Args:
        x: [P, C, H, W] observations x_0 .. x_{P-1} of one episode (or any sequence).
        sensors_next: [P - 1, S] readings s_1 .. s_{P-1}.

    Returns:
        [P - 1, S] each: the errors at j = 0 .. P-2.
    """
    with torch.no_grad():
        logits = predictor(x).float()
        sensors = torch.cat([sensors_next[:1], sensors_next])  # s_0 is never read
        return predictor_td(logits, sensors, sup)[1]


class Learner:
    """Owns the networks, their targets and optimizers; :meth:`step` is one update.

    Each torso runs once per batch (every predictor position in one forward, one online agent
    torso for critic and policy, one target torso), convolutions take channels-last inputs,
    and distributions are projected in O(K) (the supports are evenly spaced).

    Args:
        cfg: the run configuration.
        sensor_bounds: [S, 2] bounds of the configured sensors.
        device: torch device.
    """

    def __init__(self, cfg: RunConfig, sensor_bounds: np.ndarray, device: torch.device | str = "cpu") -> None:
        self.cfg = cfg
        self.device = torch.device(device)
        # the supports on the learner's device, once: every update reads them
        sup = make_supports(cfg, sensor_bounds)
        self.sup = dataclasses.replace(sup, sensor_atoms=sup.sensor_atoms.to(self.device), critic_atoms=sup.critic_atoms.to(self.device))
        self.predictor, self.agent = (m.to(self.device, memory_format=torch.channels_last) for m in build_networks(cfg))
        a = cfg.agent
        self.bf16 = cfg.precision == "bf16"
        if self.bf16 and self.device.type == "cpu":
            from looking.machine import machine

            if not machine()["cpu_bf16"]:
                log.warning(
                    "precision=bf16 on a CPU without bf16 units (no AVX512-BF16 or AMX in /proc/cpuinfo): torch "
                    "emulates it, about 3x slower than fp32 here (docs/benchmarks.md); use --precision fp32"
                )
        self.d4pg = D4PG(self.agent, self.sup.critic_atoms, a.policy_lr, a.critic_lr, a.target_tau, a.grad_clip, a.preact_penalty, bf16=self.bf16)
        self.agent_target = self.d4pg.agent_target
        # Evaluation only: never acts while training, trains nothing (AgentConfig.eval_ema_rate).
        self.agent_ema = None if a.eval_ema_rate is None else copy.deepcopy(self.agent).requires_grad_(False)
        self.predictor_opt = adam(self.predictor.parameters(), cfg.predictor.learning_rate)
        self.updates = 0
        self.sensor_names = cfg.env.target_sensors
        contrast = a.reward_contrast
        self.reward_contrast = torch.tensor(contrast, dtype=torch.float32, device=self.device) if contrast else None
        if cfg.compile:
            # In place (nn.Module.compile), so state_dict keys and checkpoints are unchanged.
            for module in (self.predictor, self.agent.torso, self.agent_target.torso):
                module.compile()

    @property
    def agent_learns(self) -> bool:
        """Whether an update can change the agent (False for the Random and Geometric
        baselines, whose policy and critic learning rates are 0)."""
        return self.cfg.agent.policy_lr > 0 or self.cfg.agent.critic_lr > 0

    # -- one update -----------------------------------------------------------------

    def step(self, batch: Batch) -> dict[str, float]:
        """One update of all three networks; returns scalar metrics. Where the agent cannot
        learn (:attr:`agent_learns` False) only the predictor's update is computed: Adam at
        rate 0 would leave the agent as it is, at a third more of the update's time."""
        if not self.agent_learns:
            return self.predictor_step(batch)
        dev, sup, n, a = self.device, self.sup, self.sup.n_step, self.cfg.agent
        frames, sensors, action, target_idx = self._window(batch)
        bsz, num_sensors = frames.shape[0], len(self.sensor_names)
        # Relabelling: every transition once per target sensor, rows (b, i) transition-major.
        copies = num_sensors if a.relabel_targets else 1
        row_target = torch.arange(num_sensors, device=dev).repeat(bsz) if copies > 1 else target_idx
        onehot = nn.functional.one_hot(row_target, num_sensors).float()
        # The predictor and the agent see independently shifted copies of the window.
        x_pred = self._pairs(frames, self.cfg.predictor.augment_shift)
        x = x_pred if self.cfg.predictor.augment_shift == a.augment_shift == 0 else self._pairs(frames, a.augment_shift)

        # 1. Predictor: TD losses at x_t .. x_{t+n}, one forward over every position.
        td, errors = predictor_td(self._predict(x_pred), sensors, sup)  # [B, P-1, S]
        predictor_loss = td.mean(dim=(0, 1)).sum()
        # 2. Learned rewards r_{t+i} = -L^{target}_{t+i+1}, i = 0 .. n-1, no gradient.
        rewards = self._rewards(errors, row_target.view(bsz, copies))  # [B * copies, n]
        with torch.no_grad():
            n_step_return = (rewards * sup.gamma ** torch.arange(n, device=dev, dtype=torch.float32)).sum(dim=1)
            bootstrap_discount = torch.full((bsz * copies,), sup.gamma**n, device=dev)
        # 3. Critic on (x_t, a_t) against the target networks at x_{t+n}; DPG for the policy.
        critic_loss, policy_loss, logits_q = self.d4pg.losses(x[:, 0], x[:, n], onehot, action, n_step_return, bootstrap_discount, copies)
        losses = {"predictor_loss": predictor_loss, "critic_loss": critic_loss, "policy_loss": policy_loss}
        self._check_finite(losses)

        # 4. Gradient steps; each loss moves only its own parameters.
        pred_norm = self._predictor_apply(predictor_loss)
        critic_norm, policy_norm = self.d4pg.apply(critic_loss, policy_loss)
        if self.agent_ema is not None:
            polyak_(self.agent_ema, self.agent, a.eval_ema_rate)
        self.updates += 1

        return {
            **{k: float(v.detach()) for k, v in losses.items()},
            **self._error_metrics(errors),
            "q_mean": float(categorical_mean(logits_q.detach(), self.sup.critic_atoms).mean()),
            "reward_mean": float(rewards.mean()),
            "grad_norm_predictor": pred_norm,
            "grad_norm_critic": critic_norm,
            "grad_norm_policy": policy_norm,
            # learner updates between the policy that acted and this update
            "policy_lag": self.updates - 1 - batch.mean_version(),
        }

    def predictor_step(self, batch: Batch) -> dict[str, float]:
        """An update of the predictor alone (the Blind, Random, Geometric and Oracle rows)."""
        frames, sensors, _, _ = self._window(batch)
        td, errors = predictor_td(self._predict(self._pairs(frames, self.cfg.predictor.augment_shift)), sensors, self.sup)
        predictor_loss = td.mean(dim=(0, 1)).sum()
        self._check_finite({"predictor_loss": predictor_loss})
        self._predictor_apply(predictor_loss)
        self.updates += 1
        return {"predictor_loss": float(predictor_loss.detach()), **self._error_metrics(errors), "policy_lag": self.updates - 1 - batch.mean_version()}

    def rewards(self, batch: Batch) -> torch.Tensor:
        """The learned rewards r_t .. r_{t+n-1} of a batch for its episodes' targets, [B, n], as :meth:`step` computes them."""
        with torch.no_grad():
            frames, sensors, _, target_idx = self._window(batch)
            _, errors = predictor_td(self._predict(self._pairs(frames)), sensors, self.sup)
            return self._rewards(errors, target_idx.view(-1, 1))

    # -- helpers ----------------------------------------------------------------------

    def _rewards(self, errors: PredictionErrors, row_target: torch.Tensor) -> torch.Tensor:
        """Rewards [B * copies, n] from the errors [B, P-1, S] for row targets [B, copies]."""
        n = self.sup.n_step
        positions = errors.L.shape[1]
        at_target = errors.L.transpose(1, 2).gather(1, row_target.unsqueeze(2).expand(-1, -1, positions))  # [B, copies, P-1]
        contrast = None if self.reward_contrast is None else self.reward_contrast[row_target.reshape(-1)]
        return learned_reward(at_target[:, :, 1 : n + 1].reshape(-1, n), self.sup.reward_bound, contrast, self.cfg.predictor.num_atoms)

    def _predictor_apply(self, predictor_loss: torch.Tensor) -> float:
        """The predictor's gradient step; returns its gradient norm."""
        self.predictor_opt.zero_grad(set_to_none=True)
        predictor_loss.backward()
        norm = clip_grads(self.predictor.parameters(), self.cfg.agent.grad_clip)
        self.predictor_opt.step()
        return norm

    def _check_finite(self, losses: dict[str, torch.Tensor]) -> None:
        for name, value in losses.items():
            if not torch.isfinite(value):
                raise TrainingDiverged(f"{name} became {value.item()} at update {self.updates}; the run stops and keeps its last good checkpoint")

    def _error_metrics(self, errors: PredictionErrors) -> dict[str, float]:
        """Per-sensor batch means of L and KL at x_t (one device-to-host copy)."""
        per_l, per_kl = torch.stack([errors.L[:, 0].mean(dim=0), errors.KL[:, 0].mean(dim=0)]).tolist()
        metrics = {f"predictor_L/{name}": v for name, v in zip(self.sensor_names, per_l)}
        metrics.update({f"predictor_KL/{name}": v for name, v in zip(self.sensor_names, per_kl)})
        return metrics

    def _window(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Device tensors of a batch: frames [B, n+3, N, H, W, 3] uint8 (f_{t-1} .. f_{t+n+1}),
        sensors [B, P, S] (s_t .. s_{t+n+1}), actions [B, 4], target indices [B]."""
        dev = self.device
        with warnings.catch_warnings():  # batches from Ray are read-only views; nothing here writes to them
            warnings.simplefilter("ignore", UserWarning)
            frames = torch.as_tensor(batch.frames).to(dev, non_blocking=True)  # numpy or a DeviceReplay's tensors
        sensors = torch.as_tensor(batch.sensors).to(dev)
        return frames, sensors, torch.as_tensor(batch.actions).to(dev), torch.as_tensor(batch.target).to(dev)

    def _pairs(self, frames: torch.Tensor, shift: int = 0) -> torch.Tensor:
        """Inputs x [B, P, C, H, W] for x_t .. x_{t+n+1} from a window's frames, after a random
        shift of up to ``shift`` pixels per window (0: none)."""
        frames = random_shift(frames, shift)
        bsz, positions = frames.shape[0], frames.shape[1] - 1
        # x_j = (f_{j-1}, f_j): a sliding pair over the window's frames.
        pairs = frames.unfold(1, 2, 1).permute(0, 1, 6, 2, 3, 4, 5)  # [B, P, 2, N, H, W, 3]
        _, _, two, n, h, w, c = pairs.shape
        return frames_to_input(pairs.reshape(bsz * positions, *pairs.shape[2:]), channels_last=True).view(bsz, positions, two * n * c, h, w)

    def _predict(self, x: torch.Tensor) -> torch.Tensor:
        """Predictor logits at every position: [B, P, C, H, W] -> [B, P, S, K] (fp32)."""
        bsz, positions = x.shape[:2]
        with torch.autocast(x.device.type, dtype=torch.bfloat16, enabled=self.bf16):
            flat = x.reshape(bsz * positions, *x.shape[2:]).contiguous(memory_format=torch.channels_last)
            logits = self.predictor(flat).view(bsz, positions, self.predictor.num_sensors, self.predictor.num_atoms)
        return logits.float()  # losses and projections in fp32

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
