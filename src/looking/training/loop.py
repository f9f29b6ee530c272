"""The in-process training run: an acting loop and the learner alternating (as CleanRL does).

One iteration: act one whole episode (round robin over ``num_envs`` environments), insert
it into replay, then let the learner take batches while the samples-per-insert limiter
allows. Checkpoints are taken between iterations, where the whole state (networks,
optimizers, replay, every RNG) is consistent, so a resumed run continues exactly as an
uninterrupted one would have.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from looking.config import RunConfig, config_to_dict
from looking.env.gym import LookAtEnv
from looking.env.reset import reset_options, widening
from looking.errors import CheckpointError, ConfigError, RunExists
from looking.evaluation.metrics import episode_metrics
from looking.learner import Learner, TrainingDiverged
from looking.machine import machine, resolve_device, software
from looking.replay import Batch, Episode, RateLimiter, Replay
from looking.training.actor import Actor, run_episode, training_actor
from looking.training.checkpoint import (
    checkpoints,
    first_line,
    first_readable,
    latest_checkpoint,
    load_replay,
    load_run_config,
    load_state,
    save_checkpoint,
    save_milestone,
    write_atomic_text,
)
from looking.training.logger import RunLogger

log = logging.getLogger(__name__)

#: Fields a resumed run may change (everything else is the saved config's).
RESUME_OVERRIDES = ("total_env_steps", "actors", "ray_address", "eval_every_s")


def resolve_run(
    cfg: RunConfig | None, run_dir: Path, resume: bool, overrides: dict[str, Any] | None = None
) -> tuple[RunConfig, Path | None]:
    """The config a run uses and the checkpoint it resumes from (None for a new run).

    A new run needs ``cfg`` and an empty run directory; a resumed run takes the saved
    config, with only the fields in :data:`RESUME_OVERRIDES` replaced by ``overrides``.
    """
    run_dir = Path(run_dir)
    overrides = dict(overrides or {})
    bad = sorted(set(overrides) - set(RESUME_OVERRIDES))
    if bad:
        raise ConfigError(f"a resumed run keeps its saved config; only {', '.join(RESUME_OVERRIDES)} may change, not {', '.join(bad)}")
    if not resume:
        if cfg is None:
            raise ConfigError("a new run needs a config")
        if (run_dir / "config.json").exists():
            raise RunExists(f"{run_dir} already holds a run; pass --resume to continue it or choose another --run-dir")
        return dataclasses.replace(cfg, **overrides) if overrides else cfg, None
    saved = load_run_config(run_dir)
    found = checkpoints(run_dir)
    if not found:
        raise CheckpointError(f"--resume: {run_dir} has no complete checkpoint under {run_dir / 'checkpoints'}; start a new run")
    checkpoint = found[0]  # RunBase falls back to older ones if this one cannot be read
    return dataclasses.replace(saved, **overrides) if overrides else saved, checkpoint


class RunBase:
    """What the in-process and the distributed run share: the run directory, the learner,
    logging, checkpoints, the learner update with its NaN check, and the summary.

    Subclasses provide acting and replay (:meth:`_setup_acting`, :meth:`run`) and
    their part of the checkpoint (:meth:`_acting_state`, :meth:`_restore_acting`).
    """

    def __init__(self, cfg: RunConfig, run_dir: Path, checkpoint: Path | None, progress: bool = True) -> None:
        self.run_dir = Path(run_dir)
        self.cfg = cfg
        self.progress = progress
        if cfg.threads:
            torch.set_num_threads(cfg.threads)
        self.device = resolve_device(cfg.device)
        torch.manual_seed(cfg.seed)
        bounds, frame_shape = self._setup_acting()
        self.frame_shape = frame_shape
        self.learner = Learner(cfg, bounds, device=self.device)
        self.env_steps = 0
        self.episodes = 0
        self.acting_s = 0.0
        self.learning_s = 0.0
        self.resumes = 0
        wall_offset = 0.0
        if checkpoint is not None:
            checkpoint, state = first_readable(self.run_dir, self._restore)
            self.env_steps, self.episodes = int(state["env_steps"]), int(state["episodes"])
            self.acting_s, self.learning_s = float(state["acting_s"]), float(state["learning_s"])
            self.resumes = int(state.get("resumes", 0)) + 1
            torch.set_rng_state(state["torch_rng"])
            wall_offset = float(state["wall_s"])
            log.info("resumed %s at %d env steps, %d updates", checkpoint, self.env_steps, self.learner.updates)
        else:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            write_atomic_text(self.run_dir / "config.json", json.dumps(config_to_dict(cfg), indent=2))
        self._milestones_done = self.env_steps // cfg.milestone_every_steps if cfg.milestone_every_steps else 0
        self.logger = RunLogger(self.run_dir, resume_env_steps=self.env_steps if checkpoint else None, wall_offset=wall_offset)
        self._stop = False

    def _restore(self, checkpoint: Path) -> dict[str, Any]:
        """Load a checkpoint into the learner and the acting side; its state. Raises
        CheckpointError (and changes nothing that a fallback would not overwrite) when any
        of its files cannot be read."""
        state = load_state(checkpoint)
        try:
            self.learner.load_state_dict(state["learner"])
        except (KeyError, RuntimeError, ValueError) as exc:
            raise CheckpointError(f"{checkpoint / 'state.pt'} does not fit this run's networks ({first_line(exc)})") from exc
        self._restore_acting(state, checkpoint)
        return state

    # -- hooks ------------------------------------------------------------------------

    def _setup_acting(self) -> tuple[np.ndarray, tuple[int, ...]]:
        """Build acting and replay; return the sensor bounds [S, 2] and the frame shape."""
        raise NotImplementedError

    def _acting_state(self) -> dict[str, Any]:
        return {}

    def _restore_acting(self, state: dict[str, Any], checkpoint: Path) -> None:
        pass

    # -- state ------------------------------------------------------------------------

    def _state(self) -> dict[str, Any]:
        return {
            "config": config_to_dict(self.cfg),
            "learner": self.learner.state_dict(),
            "env_steps": self.env_steps,
            "episodes": self.episodes,
            "wall_s": self.logger.wall_s,
            "acting_s": self.acting_s,
            "learning_s": self.learning_s,
            "resumes": self.resumes,
            "torch_rng": torch.get_rng_state(),
            **self._acting_state(),
        }

    def _save(self, replay: object | None) -> Path:
        """Write a checkpoint with ``replay`` (anything with ``save(path)``) when configured."""
        path = save_checkpoint(self.run_dir, self.env_steps, self._state(), replay if self.cfg.checkpoint_replay else None)
        self.logger.flush()
        return path

    def _maybe_milestone(self) -> None:
        """Keep the state at every ``milestone_every_steps`` boundary crossed (between iterations)."""
        every = self.cfg.milestone_every_steps
        if every and self.env_steps // every > self._milestones_done:
            save_milestone(self.run_dir, self.env_steps, self._state())
            self._milestones_done = self.env_steps // every

    def _on_sigint(self, signum: int, frame: object) -> None:
        if self._stop:
            raise KeyboardInterrupt
        self._stop = True
        log.warning("interrupt: checkpointing and stopping (press Ctrl-C again to abort)")

    @contextlib.contextmanager
    def _running(self) -> Iterator[tqdm]:
        """The frame of a run's loop: Ctrl-C asks it to stop, a progress bar over env
        steps; on the way out the bar closes, the handler is restored, logs are flushed."""
        previous = signal.signal(signal.SIGINT, self._on_sigint)
        bar = tqdm(
            total=self.cfg.total_env_steps, initial=self.env_steps, unit="step", dynamic_ncols=True, disable=not self.progress, desc="train"
        )
        try:
            yield bar
        finally:
            bar.close()
            signal.signal(signal.SIGINT, previous)
            self.logger.flush()

    # -- learning ---------------------------------------------------------------------

    def _learn(self, batch: Batch, extra: dict[str, float] | None = None) -> dict[str, float]:
        """One learner update on ``batch``; logs every ``log_every_updates``."""
        t0 = time.perf_counter()
        try:
            metrics = self.learner.step(batch)
        except TrainingDiverged:
            self.logger.flush()
            log.error("training diverged; the last good checkpoint is %s", latest_checkpoint(self.run_dir))
            raise
        self.learning_s += time.perf_counter() - t0
        if self.learner.updates % self.cfg.log_every_updates == 0:
            metrics.update(
                env_steps_per_s=self.env_steps / max(self.acting_s, 1e-9),
                updates_per_s=self.learner.updates / max(self.learning_s, 1e-9),
            )
            metrics.update(extra or {})
            self.logger.log("update", self.env_steps, self.learner.updates, metrics)
        return metrics

    def _log_episode(self, episode: Episode, kind: str = "episode") -> None:
        m = episode_metrics(self.learner, episode)
        target = self.cfg.env.target_sensors[episode.target]
        record: dict[str, Any] = {"target": target}
        for key, value in m.items():
            record[f"{key}/{target}"] = value
        if kind == "episode" and self.cfg.curriculum.enabled:
            record["widening"] = widening(self.cfg.curriculum, episode.version)
        self.logger.log(kind, self.env_steps, self.learner.updates, record)

    def _summary(self, **extra: Any) -> dict[str, Any]:
        return {
            "run_dir": str(self.run_dir),
            "env_steps": self.env_steps,
            "episodes": self.episodes,
            "updates": self.learner.updates,
            "wall_s": self.logger.wall_s,
            "acting_s": self.acting_s,
            "learning_s": self.learning_s,
            "acting_share": self.acting_s / max(self.logger.wall_s, 1e-9),
            "learning_share": self.learning_s / max(self.logger.wall_s, 1e-9),
            # each part's own rate (per second spent acting, per second spent learning) ...
            "env_steps_per_s": self.env_steps / max(self.acting_s, 1e-9),
            "updates_per_s": self.learner.updates / max(self.learning_s, 1e-9) if self.learner.updates else 0.0,
            # ... and the run's, over its wall time (counted across resumes)
            "env_steps_per_wall_s": self.env_steps / max(self.logger.wall_s, 1e-9),
            "device": str(self.device),
            "stopped_early": self._stop,
            # a seed repeats a run bit for bit only on the same versions and vector units
            "software": software(),
            "machine": machine(),
            **extra,
        }

    def _finish(self, summary: dict[str, Any]) -> dict[str, Any]:
        write_atomic_text(self.run_dir / "summary.json", json.dumps(summary, indent=2))
        from looking.training.curves import plot_run

        plot_run(self.run_dir)
        return summary

    def close(self) -> None:
        """Release log files (subclasses release their acting too)."""
        self.logger.close()


class Trainer(RunBase):
    """A resumable training run in one process: play an episode, store it, learn while the
    samples-per-insert limiter allows.

    Args:
        cfg: the run's configuration; when resuming it may be None (the saved one is
            used in any case).
        run_dir: where everything goes.
        resume: continue from the run directory's latest checkpoint.
        progress: show a progress bar.
        overrides: when resuming, fields of :data:`RESUME_OVERRIDES` to change (a new
            ``total_env_steps`` extends a finished run).
    """

    def __init__(
        self, cfg: RunConfig | None, run_dir: Path, resume: bool = False, progress: bool = True, overrides: dict | None = None
    ) -> None:
        cfg, checkpoint = resolve_run(cfg, run_dir, resume, overrides)
        super().__init__(cfg, run_dir, checkpoint, progress)
        if checkpoint is None:
            for i, env in enumerate(self.envs):
                env.reset(seed=cfg.seed * 1000 + i)  # seeds each env's generator once

    def _setup_acting(self) -> tuple[np.ndarray, tuple[int, ...]]:
        cfg = self.cfg
        self.envs = [LookAtEnv(cfg.env) for _ in range(cfg.num_envs)]
        frame_shape = self.envs[0].observation_space["image"].shape
        self.replay = Replay(cfg.replay.capacity, frame_shape, len(cfg.env.target_sensors), cfg.agent.n_step, seed=cfg.seed + 1)
        self.limiter = RateLimiter(cfg.replay.samples_per_insert, cfg.replay.min_size, cfg.replay.batch_size, cfg.replay.spi_tolerance)
        self.actor_rng = np.random.default_rng(cfg.seed + 2)
        return self.envs[0].task.sensors.bounds, frame_shape

    def _acting_state(self) -> dict[str, Any]:
        """The actor-noise and environment generator states."""
        return {"actor_rng": self.actor_rng.bit_generator.state, "env_rngs": [env.np_random.bit_generator.state for env in self.envs]}

    def _restore_acting(self, state: dict[str, Any], checkpoint: Path) -> None:
        self.actor_rng.bit_generator.state = state["actor_rng"]
        for env, rng_state in zip(self.envs, state["env_rngs"]):
            env.reset(seed=0)  # creates the generator; its state is replaced next
            env.np_random.bit_generator.state = rng_state
        replay_file = checkpoint / "replay.npz"
        if replay_file.exists():
            load_replay(self.replay, replay_file)
        else:  # replay was not checkpointed: refill it before learning again
            self.replay.inserted, self.replay.sampled = 0, 0
            log.warning("checkpoint has no replay; the resumed run refills replay before learning")

    def checkpoint(self) -> Path:
        """Write a checkpoint now (call only between iterations)."""
        return self._save(self.replay)

    # -- the loop ---------------------------------------------------------------------

    def run(self) -> dict[str, Any]:
        """Train to ``total_env_steps``; returns a summary. Raises TrainingDiverged on NaN.

        One iteration: play an episode with the current policy, store it, then learn while
        the limiter allows; a checkpoint or milestone falls between iterations.
        """
        cfg = self.cfg
        actor = self._make_actor()
        last_ckpt = time.monotonic()
        metrics: dict[str, float] = {}
        with self._running() as bar:
            while self.env_steps < cfg.total_env_steps and not self._stop:
                # Actors wait while the learner is behind its ratio (only after a resume
                # without replay can this be true in one process).
                while not self.limiter.can_insert(self.replay.inserted, self.replay.sampled) and self.replay.size:
                    metrics = self._learn_one()
                t0 = time.perf_counter()
                played = self._play(actor, self.learner.updates)
                self.acting_s += time.perf_counter() - t0
                bar.update(self._store(played))
                while self.limiter.can_sample(self.replay.inserted, self.replay.sampled):
                    metrics = self._learn_one()
                self._maybe_milestone()
                if metrics:
                    shown = {"upd": self.learner.updates, "pred": f"{metrics['predictor_loss']:.3g}"}
                    if "critic_loss" in metrics:  # absent where the agent cannot learn (Random, Geometric)
                        shown["critic"] = f"{metrics['critic_loss']:.3g}"
                    bar.set_postfix(shown, refresh=False)
                if time.monotonic() - last_ckpt >= cfg.checkpoint_every_s:
                    self.checkpoint()
                    last_ckpt = time.monotonic()
            self.checkpoint()
        return self._finish(self._summary(samples_per_insert=self.replay.sampled / max(1, self.replay.inserted), **self._summary_extra()))

    def _summary_extra(self) -> dict[str, Any]:
        return {}

    def _make_actor(self) -> Actor:
        """The actor that plays training episodes, acting with the learner's own agent."""
        return training_actor(self.learner.agent, self.cfg, self.actor_rng)

    def _play(self, actor: Actor, version: int) -> Episode:
        """Play one episode (round robin over the environments) by the policy of learner update ``version``."""
        index = self.episodes % len(self.envs)
        episode, _ = run_episode(self.envs[index], actor, explore=True, version=version, options=reset_options(self.cfg, version))
        return episode

    def _store(self, episode: Episode) -> int:
        """Insert a played episode into replay and log it; returns its steps."""
        self.replay.add_episode(episode)
        self.env_steps += episode.num_transitions
        self.episodes += 1
        self._log_episode(episode)
        return episode.num_transitions

    def _learn_one(self) -> dict[str, float]:
        batch = self.replay.sample(self.cfg.replay.batch_size)
        extra = {"replay_size": self.replay.size, "samples_per_insert": self.replay.sampled / max(1, self.replay.inserted)}
        return self._learn(batch, extra)

    def close(self) -> None:
        """Release the environments and log files."""
        for env in self.envs:
            env.close()
        super().close()
