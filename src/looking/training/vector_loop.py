"""The one-device training run: a batched actor over the warp backend's worlds, replay in
device memory, and the learner, alternating as the in-process run does.

:class:`VectorTrainer` is :class:`looking.training.loop.Trainer` with its acting swapped: each
iteration resets every world (they run in lockstep), plays them to the time limit with one
policy forward per step for all worlds, and inserts the W episodes into a
:class:`~looking.replay.DeviceReplay` without leaving the device; the learner then takes
batches while the samples-per-insert limiter allows, sampled on the device. Checkpoints,
resume, NaN checks, logs and the summary are the in-process run's.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
import torch

from looking.config import RunConfig
from looking.env.vector import make_vec_env
from looking.replay import DeviceReplay, RateLimiter
from looking.training.actor import BatchedActor, VectorEpisodes, run_vector_episodes
from looking.training.checkpoint import load_replay
from looking.training.loop import RunBase, Trainer

log = logging.getLogger(__name__)

#: Episodes of each iteration's W that are scored by the predictor into ``episode`` records
#: (scoring all W would cost as much as a learner update per episode).
LOGGED_EPISODES_PER_ITERATION = 2


class VectorTrainer(Trainer):
    """A resumable run on the warp backend (``RunConfig.backend = "warp"``).

    Args:
        cfg: the resolved config (see :func:`looking.training.loop.resolve_run`).
        run_dir: where everything goes.
        checkpoint: the checkpoint to resume from, or None for a new run.
        progress: show a progress bar.
    """

    def __init__(self, cfg: RunConfig, run_dir: Path, checkpoint: Path | None, progress: bool = True) -> None:
        RunBase.__init__(self, cfg, run_dir, checkpoint, progress)  # not Trainer's: no per-env seeding

    def _setup_acting(self) -> tuple[np.ndarray, tuple[int, ...]]:
        cfg = self.cfg
        self.env = make_vec_env(cfg.env, cfg.num_worlds, backend="warp", device=str(self.device))
        self.env.generator.manual_seed(cfg.seed * 1000)
        frame_shape = self.env.single_observation_space["image"].shape
        S = len(cfg.env.target_sensors)
        self.replay = DeviceReplay(cfg.replay.capacity, frame_shape, S, cfg.agent.n_step, seed=cfg.seed + 1, device=self.device)
        self.limiter = RateLimiter(cfg.replay.samples_per_insert, cfg.replay.min_size, cfg.replay.batch_size, cfg.replay.spi_tolerance)
        self.actor_generator = torch.Generator(device=self.device)
        self.actor_generator.manual_seed(cfg.seed + 2)
        log.info(
            "warp backend: %d worlds on %s; replay %.2f GB on %s",
            cfg.num_worlds,
            self.env.device,
            self.replay.nbytes / 1e9,
            self.device,
        )
        return self.env.sensors.bounds, frame_shape

    def _acting_state(self) -> dict[str, Any]:
        return {"actor_generator": self.actor_generator.get_state(), "env_generator": self.env.generator.get_state()}

    def _restore_acting(self, state: dict[str, Any], checkpoint: Path) -> None:
        self.actor_generator.set_state(state["actor_generator"])
        self.env.generator.set_state(state["env_generator"])
        replay_file = checkpoint / "replay.npz"
        if replay_file.exists():
            load_replay(self.replay, replay_file)
        else:
            self.replay.inserted, self.replay.sampled = 0, 0
            log.warning("checkpoint has no replay; the resumed run refills replay before learning")

    def _make_actor(self) -> BatchedActor:
        return BatchedActor(self.learner.agent, self.cfg.agent.sigma, self.actor_generator)

    def _play(self, actor: BatchedActor, version: int) -> tuple[VectorEpisodes, int]:
        """Play every world's episode."""
        return run_vector_episodes(self.env, actor, explore=True), version

    def _store(self, played: tuple[VectorEpisodes, int]) -> int:
        """Insert every world's episode into the device replay; returns the transitions."""
        batch, version = played
        self.replay.add_episodes(batch.frames, batch.sensors, batch.actions, batch.targets, version)
        worlds, steps = batch.actions.shape[:2]
        self.env_steps += worlds * steps
        self.episodes += worlds
        for world in range(min(worlds, LOGGED_EPISODES_PER_ITERATION)):
            self._log_episode(batch.episode(world, version))
        return worlds * steps

    def _summary_extra(self) -> dict[str, Any]:
        return {"backend": "warp", "num_worlds": self.cfg.num_worlds, "replay_device": str(self.replay.device)}

    def close(self) -> None:
        """Release the environment and log files."""
        self.env.close()
        RunBase.close(self)  # Trainer.close would close CPU environments this run has none of
