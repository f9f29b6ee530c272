"""Acting on the warp backend: every world batched on one device, replay in device memory.

Each iteration resets every world (they run in lockstep), plays them to the time limit with one
policy forward per step for all worlds, and inserts the W episodes into a
:class:`~looking.replay.DeviceReplay` without leaving the device; the learner then samples on
the device. The loop, checkpoints and summary are :class:`~looking.training.loop.Run`'s.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import torch

from looking.config import RunConfig
from looking.env.vector import make_vec_env
from looking.replay import DeviceReplay, RateLimiter
from looking.training.actor import BatchedActor, run_vector_episodes
from looking.training.loop import Acted, LocalReplay, Run

log = logging.getLogger(__name__)

#: Episodes of each iteration's W that are scored by the predictor into ``episode`` records
#: (scoring all W would cost as much as a learner update per episode).
LOGGED_EPISODES_PER_ITERATION = 2


class BatchedWorlds(LocalReplay):
    """``RunConfig.num_worlds`` worlds of the warp backend on ``device``, acted in lockstep by
    the learner's own agent."""

    def __init__(self, cfg: RunConfig, device: torch.device) -> None:
        self.cfg = cfg
        self.env = make_vec_env(cfg.env, cfg.num_worlds, backend="warp", device=str(device))
        self.env.generator.manual_seed(cfg.seed * 1000)
        self.frame_shape = self.env.single_observation_space["image"].shape
        self.sensor_bounds = self.env.sensors.bounds
        S = len(cfg.env.target_sensors)
        self.replay_buffer = DeviceReplay(cfg.replay.capacity, self.frame_shape, S, cfg.agent.n_step, seed=cfg.seed + 1, device=device)
        self.limiter = RateLimiter(cfg.replay.samples_per_insert, cfg.replay.min_size, cfg.replay.batch_size, cfg.replay.spi_tolerance)
        self.actor_generator = torch.Generator(device=device)
        self.actor_generator.manual_seed(cfg.seed + 2)
        self.actor: BatchedActor | None = None
        log.info("warp backend: %d worlds on %s; replay %.2f GB on %s", cfg.num_worlds, self.env.device, self.replay_buffer.nbytes / 1e9, device)

    def start(self, run: Run, resumed: bool) -> None:
        self.actor = BatchedActor(run.learner.agent, self.cfg.agent.sigma, self.actor_generator, epsilon=self.cfg.agent.epsilon)

    def act(self, run: Run) -> Acted:
        if not self.acting_allowed():
            return Acted()
        t0 = time.perf_counter()
        version = run.learner.updates
        self.actor.sigma = self.cfg.agent.sigma_at(version)  # the annealed noise, if any (else sigma)
        batch = run_vector_episodes(self.env, self.actor, explore=True)
        acting_s = time.perf_counter() - t0
        self.replay_buffer.add_episodes(batch.frames, batch.sensors, batch.actions, batch.targets, version)
        worlds, steps = batch.actions.shape[:2]
        logged = [batch.episode(w, version) for w in range(min(worlds, LOGGED_EPISODES_PER_ITERATION))]
        return Acted(worlds * steps, worlds, acting_s, logged)

    def state(self, run: Run) -> dict[str, Any]:
        return {"actor_generator": self.actor_generator.get_state(), "env_generator": self.env.generator.get_state()}

    def restore(self, run: Run, state: dict[str, Any], checkpoint: Path) -> None:
        self.actor_generator.set_state(state["actor_generator"])
        self.env.generator.set_state(state["env_generator"])
        super().restore(run, state, checkpoint)

    def summary(self, run: Run) -> dict[str, Any]:
        return {**super().summary(run), "backend": "warp", "num_worlds": self.cfg.num_worlds, "replay_device": str(self.replay_buffer.device)}

    def close(self) -> None:
        self.env.close()
