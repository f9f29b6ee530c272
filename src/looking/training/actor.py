"""The acting side: policy with exploration noise, frame pairing, and episode collection."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from looking.env.gym import LookAtEnv
from looking.errors import ConfigError
from looking.nets.heads import Agent
from looking.nets.impala import frames_to_input
from looking.replay import Episode

if TYPE_CHECKING:
    from looking.config import RunConfig

#: Camera policies an actor can play (see :class:`Actor`).
POLICIES = ("agent", "swapped", "zero", "random")


def _check_policy(policy: str) -> None:
    if policy not in POLICIES:
        raise ConfigError(f"policy={policy!r} is invalid; allowed {', '.join(repr(p) for p in POLICIES)}")


class Actor:
    """Selects camera actions from frame pairs (x_t = (f_{t-1}, f_t), with f_{-1} = f_0).

    Args:
        agent: the agent network (in-process: the learner's own, always fresh).
        num_targets: size of the one-hot target input.
        sigma: std of the Gaussian exploration noise (0 for evaluation).
        rng: generator of the noise.
        epsilon: probability that an exploring action is instead uniform in [-1, 1]^4
            (epsilon-greedy, ``AgentConfig.epsilon``); 0 draws nothing from ``rng``.
        sigma_at: the noise's std by the learner update of the policy playing an episode
            (``AgentConfig.sigma_at``, an annealed noise); None: ``sigma`` throughout.
        policy: one of :data:`POLICIES`: ``"agent"`` (the network), ``"swapped"`` (the
            network told the next target's one-hot, i -> i + 1 mod S: the swapped-target
            test of paper section 4.6), ``"zero"`` (hold still) or ``"random"`` (uniform in
            [-1, 1]); the latter two ignore the network.
    """

    def __init__(
        self,
        agent: Agent,
        num_targets: int,
        sigma: float,
        rng: np.random.Generator,
        policy: str = "agent",
        epsilon: float = 0.0,
        sigma_at: Callable[[int], float] | None = None,
    ) -> None:
        _check_policy(policy)
        self.agent, self.num_targets, self.sigma, self.rng, self.policy = agent, num_targets, sigma, rng, policy
        self.epsilon, self.sigma_at = epsilon, sigma_at
        self._prev: np.ndarray | None = None

    def begin_episode(self, obs: dict[str, np.ndarray], version: int = 0) -> None:
        """Start pairing frames from an episode's first observation; ``version``: the learner
        update of the policy playing it (the annealed noise's std follows it)."""
        self._prev = obs["image"]
        if self.sigma_at is not None:
            self.sigma = self.sigma_at(version)

    def act(self, obs: dict[str, np.ndarray], explore: bool = True) -> np.ndarray:
        """Action in [-1, 1]^4 for the current observation (noise added when exploring)."""
        if self._prev is None:
            raise RuntimeError("call begin_episode(first_obs) before act()")
        image = obs["image"]
        if self.policy == "zero":
            action = np.zeros(4)
        elif self.policy == "random":
            action = self.rng.uniform(-1.0, 1.0, 4)
        else:
            device = next(self.agent.parameters()).device
            pair = torch.from_numpy(np.stack([self._prev, image])[None]).to(device)
            with torch.no_grad():
                x = frames_to_input(pair, channels_last=False)
                one_hot = np.roll(obs["target"], 1) if self.policy == "swapped" else obs["target"]
                target = torch.from_numpy(one_hot[None]).to(device)
                action = self.agent.act(x, target)[0].cpu().numpy().astype(np.float64)
            if explore and self.sigma > 0:
                action = action + self.rng.normal(0.0, self.sigma, 4)
            if explore and self.epsilon > 0 and self.rng.random() < self.epsilon:
                action = self.rng.uniform(-1.0, 1.0, 4)
        self._prev = image
        return np.clip(action, -1.0, 1.0).astype(np.float32)


def training_actor(agent: Agent, cfg: RunConfig, rng: np.random.Generator) -> Actor:
    """The :class:`Actor` that a run's training episodes are played with: ``cfg``'s targets and
    exploration (``AgentConfig.sigma``, its anneal, and ``epsilon``), drawn from ``rng``."""
    sigma_at = cfg.agent.sigma_at if cfg.agent.sigma_final is not None else None
    return Actor(agent, len(cfg.env.target_sensors), cfg.agent.sigma, rng, epsilon=cfg.agent.epsilon, sigma_at=sigma_at)


class BatchedActor:
    """:class:`Actor` for W worlds at once, in torch on the agent's device: one policy
    forward per step for every world, Gaussian noise (and epsilon-greedy uniform actions) per
    world from ``generator``.

    Observations are a vector environment's (``image`` [W, N, H, W, 3] uint8 and
    ``target`` [W, S], torch tensors or numpy arrays); actions come back as a [W, 4] tensor.
    """

    def __init__(
        self, agent: Agent, sigma: float, generator: torch.Generator, policy: str = "agent", epsilon: float = 0.0
    ) -> None:
        _check_policy(policy)
        self.agent, self.sigma, self.generator, self.policy, self.epsilon = agent, sigma, generator, policy, epsilon
        self.device = next(agent.parameters()).device
        self._prev: torch.Tensor | None = None

    def begin_episode(self, obs: dict) -> None:
        """Start pairing frames from the first observations."""
        self._prev = torch.as_tensor(obs["image"], device=self.device)

    def act(self, obs: dict, explore: bool = True) -> torch.Tensor:
        """[W, 4] actions in [-1, 1] (noise added when exploring)."""
        if self._prev is None:
            raise RuntimeError("call begin_episode(first_obs) before act()")
        image = torch.as_tensor(obs["image"], device=self.device)
        shape = (image.shape[0], 4)
        if self.policy == "zero":
            action = torch.zeros(shape, device=self.device)
        elif self.policy == "random":
            action = torch.rand(shape, generator=self.generator, device=self.device) * 2.0 - 1.0
        else:
            with torch.no_grad():
                x = frames_to_input(torch.stack([self._prev, image], dim=1), channels_last=False)
                one_hot = torch.as_tensor(obs["target"], device=self.device)
                if self.policy == "swapped":
                    one_hot = one_hot.roll(1, dims=-1)
                action = self.agent.act(x, one_hot).float()
            if explore and self.sigma > 0:
                action = action + torch.randn(shape, generator=self.generator, device=self.device) * self.sigma
            if explore and self.epsilon > 0:
                pick = torch.rand(shape[:1], generator=self.generator, device=self.device) < self.epsilon
                uniform = torch.rand(shape, generator=self.generator, device=self.device) * 2.0 - 1.0
                action = torch.where(pick[:, None], uniform, action)
        self._prev = image
        return action.clamp(-1.0, 1.0)


@dataclass
class VectorEpisodes:
    """W episodes played side by side (device tensors), as :meth:`Replay.add_episodes` takes them."""

    frames: torch.Tensor
    """[W, T + 1, N, H, W, 3] uint8."""
    sensors: torch.Tensor
    """[W, T + 1, S] float32 (after noise)."""
    actions: torch.Tensor
    """[W, T, 4] float32."""
    targets: torch.Tensor
    """[W] target indices."""
    infos: dict[str, torch.Tensor] = field(default_factory=dict)
    """With ``record_info``: per-step ``info`` fields stacked as [W, T + 1, ...]."""

    def episode(self, world: int, version: int = 0) -> Episode:
        """World ``world``'s episode on the host (for per-episode logging)."""
        return Episode(
            frames=self.frames[world].cpu().numpy(),
            sensors=self.sensors[world].float().cpu().numpy(),
            actions=self.actions[world].float().cpu().numpy(),
            target=int(self.targets[world]),
            version=version,
        )


#: The per-step ``info`` fields an evaluation keeps (see :class:`Trajectory`).
RECORDED_INFO = ("cambot_qpos", "camera_pos", "camera_xmat", "target_pos", "target_uv", "target_visible")


def run_vector_episodes(
    env: Any, actor: BatchedActor, explore: bool = True, options: dict | None = None, seed: int | None = None, record_info: bool = False
) -> VectorEpisodes:
    """Reset a vector environment whose worlds run in lockstep (the warp backend) and play
    every world to the time limit; returns the episodes without leaving the device."""
    obs, info = env.reset(seed=seed, options=options)
    actor.begin_episode(obs)
    frames, sensors, actions = [obs["image"]], [info["sensors"]], []
    infos: dict[str, list] = {k: [info[k]] for k in RECORDED_INFO} if record_info else {}
    for _ in range(env.max_episode_steps):  # a known length: no device-to-host sync per step
        action = actor.act(obs, explore=explore)
        obs, _, _, truncated, info = env.step(action)
        frames.append(obs["image"])
        sensors.append(info["sensors"])
        actions.append(action)
        for k, values in infos.items():
            values.append(info[k])
    if not bool(truncated.all()):
        raise RuntimeError(f"worlds did not end together after {env.max_episode_steps} steps")
    return VectorEpisodes(
        frames=torch.stack(frames, dim=1),
        sensors=torch.stack(sensors, dim=1).float(),
        actions=torch.stack(actions, dim=1).float(),
        targets=info["target_index"],
        infos={k: torch.stack(v, dim=1) for k, v in infos.items()},
    )


@dataclass
class Trajectory:
    """What an analysis needs besides the replayed data: per step of one episode."""

    cambot_qpos: list[np.ndarray] = field(default_factory=list)
    camera_pos: list[np.ndarray] = field(default_factory=list)
    camera_xmat: list[np.ndarray] = field(default_factory=list)
    target_pos: list[np.ndarray] = field(default_factory=list)
    target_uv: list[np.ndarray] = field(default_factory=list)
    target_visible: list[np.ndarray] = field(default_factory=list)
    target_occluded: list[bool] = field(default_factory=list)
    hand_in_view: list[bool] = field(default_factory=list)

    def add(self, info: dict) -> None:
        """Record one step's info."""
        self.cambot_qpos.append(info["cambot_qpos"])
        self.camera_pos.append(info["camera_pos"])
        self.camera_xmat.append(info["camera_xmat"])
        self.target_pos.append(info["target_pos"])
        self.target_uv.append(info["target_uv"])
        self.target_visible.append(info["target_visible"])
        self.target_occluded.append(bool(info.get("target_occluded", False)))
        self.hand_in_view.append(bool(info["hand_in_view"]))


def run_episode(
    env: LookAtEnv, actor: Actor, explore: bool = True, version: int = 0, options: dict | None = None
) -> tuple[Episode, Trajectory]:
    """Play one episode to its time limit; returns it for replay and its trajectory."""
    obs, info = env.reset(options=options)
    actor.begin_episode(obs, version)
    frames, sensors, actions = [obs["image"]], [info["sensors"]], []
    traj = Trajectory()
    traj.add(info)
    truncated = terminated = False
    while not (truncated or terminated):
        action = actor.act(obs, explore=explore)
        obs, _, terminated, truncated, info = env.step(action)
        frames.append(obs["image"])
        sensors.append(info["sensors"])
        actions.append(action)
        traj.add(info)
    episode = Episode(
        frames=np.stack(frames),
        sensors=np.stack(sensors).astype(np.float32),
        actions=np.stack(actions).astype(np.float32),
        target=int(info["target_index"]),
        version=version,
    )
    return episode, traj
