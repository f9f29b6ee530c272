"""The training loop: one loop for every way a run is driven (as Acme runs one agent locally
or distributed).

A :class:`Run` owns what every run has: the run directory and its lock-free parts (config,
checkpoints, milestones, logs, summary), the learner and its NaN check, Ctrl-C, the progress
bar and resume. Where experience comes from is an :class:`ActingSource`:

* :class:`InProcess` (here): ``num_envs`` environments stepped in turn in this process;
* :class:`~looking.training.batched.BatchedWorlds`: the warp backend's worlds on one device;
* :class:`~looking.training.distributed.RayActors`: acting processes on Ray feeding a replay service.

One iteration of :meth:`Run.run`: the source acts (plays an episode, W episodes, or collects
what the actors pushed) into replay, then the learner takes every batch the samples-per-insert
limiter allows. Checkpoints and milestones fall between iterations, where the whole state
(networks, optimizers, replay, every RNG) is consistent, so a resumed run continues exactly.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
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
from looking.training.actor import run_episode, training_actor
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
    checkpoint = found[0]  # Run falls back to older ones if this one cannot be read
    return dataclasses.replace(saved, **overrides) if overrides else saved, checkpoint


@dataclass
class Acted:
    """What one :meth:`ActingSource.act` added: env steps and episodes inserted into replay,
    the seconds spent acting, and the episodes to score into ``episode`` records."""

    steps: int = 0
    episodes: int = 0
    acting_s: float = 0.0
    to_log: list[Episode] = field(default_factory=list)


class ActingSource:
    """Where a run's experience comes from and its batches go through: the one interface
    between :class:`Run`'s loop and a way of acting. Subclasses set ``sensor_bounds`` ([S, 2])
    and ``frame_shape`` when built, and override what they need of the hooks below."""

    sensor_bounds: np.ndarray
    frame_shape: tuple[int, ...]
    #: The learner updates only its predictor (the camera does not learn: predictor-only jobs).
    predictor_only: bool = False
    #: The source shows its own progress bars (the run's bar over env steps stays hidden).
    own_progress: bool = False

    def start(self, run: Run, resumed: bool) -> None:
        """Called once the learner exists, before the first iteration (``resumed``: after a checkpoint was restored)."""

    def act(self, run: Run) -> Acted:
        """Play into replay; what was added (possibly nothing, when the limiter holds acting)."""
        raise NotImplementedError

    def batch(self, run: Run) -> tuple[Batch, dict[str, float]] | None:
        """The learner's next batch and scalars to log beside its metrics, or None while the limiter holds it."""
        raise NotImplementedError

    def after_update(self, run: Run) -> None:
        """Called after every learner update (weights publishing)."""

    def done(self, run: Run) -> bool:
        """Whether the run has reached its end (default: ``total_env_steps`` acted)."""
        return run.env_steps >= run.cfg.total_env_steps

    def finish(self, run: Run) -> None:
        """Called after the last iteration, before the final checkpoint."""

    def state(self, run: Run) -> dict[str, Any]:
        """This source's part of a checkpoint (its generators), and the moment to sync the run's counters."""
        return {}

    def restore(self, run: Run, state: dict[str, Any], checkpoint: Path) -> None:
        """Restore :meth:`state` and the replay of ``checkpoint``."""

    def replay(self) -> Any:
        """What a checkpoint saves as replay (anything with ``save(path)``)."""
        raise NotImplementedError

    def checkpoint_step(self, run: Run) -> int:
        """The number a checkpoint is named by (default: the run's env steps)."""
        return run.env_steps

    def postfix(self) -> dict[str, Any]:
        """Extra fields of the progress bar."""
        return {}

    def summary(self, run: Run) -> dict[str, Any]:
        """Extra fields of the run's summary."""
        return {}

    def close(self) -> None:
        """Release environments and processes."""


class LocalReplay(ActingSource):
    """A source whose replay and limiter live in this process (:class:`InProcess`, batched worlds)."""

    replay_buffer: Any
    limiter: RateLimiter

    def batch(self, run: Run) -> tuple[Batch, dict[str, float]] | None:
        r = self.replay_buffer
        if not self.limiter.can_sample(r.inserted, r.sampled):
            return None
        batch = r.sample(run.cfg.replay.batch_size)
        return batch, {"replay_size": r.size, "samples_per_insert": r.sampled / max(1, r.inserted)}

    def acting_allowed(self) -> bool:
        """Whether the limiter lets acting insert (False only while the learner is behind its
        ratio, which in one process happens only after a resume that refills replay)."""
        r = self.replay_buffer
        return self.limiter.can_insert(r.inserted, r.sampled) or not r.size

    def restore(self, run: Run, state: dict[str, Any], checkpoint: Path) -> None:
        replay_file = checkpoint / "replay.npz"
        if replay_file.exists():
            load_replay(self.replay_buffer, replay_file)
        else:  # replay was not checkpointed: refill it before learning again
            self.replay_buffer.inserted, self.replay_buffer.sampled = 0, 0
            log.warning("checkpoint has no replay; the resumed run refills replay before learning")

    def replay(self) -> Any:
        return self.replay_buffer

    def summary(self, run: Run) -> dict[str, Any]:
        r = self.replay_buffer
        return {"samples_per_insert": r.sampled / max(1, r.inserted)}


class InProcess(LocalReplay):
    """Acting in this process: ``num_envs`` environments played in turn, one whole episode per
    iteration, by the learner's own agent with exploration noise."""

    def __init__(self, cfg: RunConfig, device: torch.device) -> None:
        self.cfg = cfg
        self.envs = [LookAtEnv(cfg.env) for _ in range(cfg.num_envs)]
        self.frame_shape = self.envs[0].observation_space["image"].shape
        self.sensor_bounds = self.envs[0].task.sensors.bounds
        self.replay_buffer = Replay(cfg.replay.capacity, self.frame_shape, len(cfg.env.target_sensors), cfg.agent.n_step, seed=cfg.seed + 1)
        self.limiter = RateLimiter(cfg.replay.samples_per_insert, cfg.replay.min_size, cfg.replay.batch_size, cfg.replay.spi_tolerance)
        self.actor_rng = np.random.default_rng(cfg.seed + 2)
        self.actor: Any = None

    def start(self, run: Run, resumed: bool) -> None:
        self.actor = training_actor(run.learner.agent, self.cfg, self.actor_rng)
        if not resumed:
            for i, env in enumerate(self.envs):
                env.reset(seed=self.cfg.seed * 1000 + i)  # seeds each env's generator once

    def act(self, run: Run) -> Acted:
        if not self.acting_allowed():
            return Acted()
        t0 = time.perf_counter()
        version = run.learner.updates
        env = self.envs[run.episodes % len(self.envs)]
        episode, _ = run_episode(env, self.actor, explore=True, version=version, options=reset_options(self.cfg, version))
        acting_s = time.perf_counter() - t0
        self.replay_buffer.add_episode(episode)
        return Acted(episode.num_transitions, 1, acting_s, [episode])

    def state(self, run: Run) -> dict[str, Any]:
        return {"actor_rng": self.actor_rng.bit_generator.state, "env_rngs": [env.np_random.bit_generator.state for env in self.envs]}

    def restore(self, run: Run, state: dict[str, Any], checkpoint: Path) -> None:
        self.actor_rng.bit_generator.state = state["actor_rng"]
        for env, rng_state in zip(self.envs, state["env_rngs"]):
            env.reset(seed=0)  # creates the generator; its state is replaced next
            env.np_random.bit_generator.state = rng_state
        super().restore(run, state, checkpoint)

    def close(self) -> None:
        for env in self.envs:
            env.close()


class Run:
    """A resumable training run: the run directory, the learner, and the one loop.

    Args:
        cfg: the resolved config (:func:`resolve_run`).
        run_dir: where everything goes.
        checkpoint: the checkpoint to resume from, or None for a new run.
        source: builds the acting source for ``cfg`` on the learner's device (called after
            torch is seeded and before the networks are built).
        progress: show a progress bar.
    """

    def __init__(
        self,
        cfg: RunConfig,
        run_dir: Path,
        checkpoint: Path | None,
        source: Callable[[RunConfig, torch.device], ActingSource],
        progress: bool = True,
    ) -> None:
        self.run_dir = Path(run_dir)
        self.cfg = cfg
        self.progress = progress
        if cfg.threads:
            torch.set_num_threads(cfg.threads)
        self.device = resolve_device(cfg.device)
        torch.manual_seed(cfg.seed)
        self.source = source(cfg, self.device)
        try:
            self.learner = Learner(cfg, self.source.sensor_bounds, device=self.device)
            self.env_steps = self.episodes = self.resumes = 0
            self.acting_s = self.learning_s = 0.0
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
            self._resumed = checkpoint is not None
            self._milestones_done = self.env_steps // cfg.milestone_every_steps if cfg.milestone_every_steps else 0
            self.logger = RunLogger(self.run_dir, resume_env_steps=self.env_steps if checkpoint else None, wall_offset=wall_offset)
        except BaseException:
            self.source.close()
            raise
        self._stop = False

    # -- the loop ---------------------------------------------------------------------

    def run(self) -> dict[str, Any]:
        """Train to ``total_env_steps``; returns the summary. Raises TrainingDiverged on NaN."""
        cfg = self.cfg
        last_ckpt = time.monotonic()
        metrics: dict[str, float] = {}
        with self._running() as bar:
            self.source.start(self, self._resumed)
            while not self.source.done(self) and not self._stop:
                acted = self.source.act(self)
                self.env_steps += acted.steps
                self.episodes += acted.episodes
                self.acting_s += acted.acting_s
                for episode in acted.to_log:
                    self.log_episode(episode)
                bar.update(acted.steps)
                while (got := self.source.batch(self)) is not None:
                    metrics = self.learn(*got)
                    self.source.after_update(self)
                self._maybe_milestone()
                if metrics:
                    shown = {"upd": self.learner.updates, "pred": f"{metrics['predictor_loss']:.3g}"}
                    if "critic_loss" in metrics:  # absent where the agent cannot learn (Random, Geometric)
                        shown["critic"] = f"{metrics['critic_loss']:.3g}"
                    bar.set_postfix({**shown, **self.source.postfix()}, refresh=False)
                if time.monotonic() - last_ckpt >= cfg.checkpoint_every_s:
                    self.checkpoint()
                    last_ckpt = time.monotonic()
            self.source.finish(self)
            self.checkpoint()
        return self._finish(self._summary(**self.source.summary(self)))

    def learn(self, batch: Batch, extra: dict[str, float] | None = None) -> dict[str, float]:
        """One learner update on ``batch``; logs every ``log_every_updates`` with ``extra``."""
        t0 = time.perf_counter()
        try:
            metrics = self.learner.predictor_step(batch) if self.source.predictor_only else self.learner.step(batch)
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

    def log_episode(self, episode: Episode) -> None:
        """An ``episode`` record: the paper's per-episode L of its target (:func:`episode_metrics`)."""
        m = episode_metrics(self.learner, episode)
        target = self.cfg.env.target_sensors[episode.target]
        record: dict[str, Any] = {"target": target, **{f"{key}/{target}": value for key, value in m.items()}}
        if self.cfg.curriculum.enabled:
            record["widening"] = widening(self.cfg.curriculum, episode.version)
        self.logger.log("episode", self.env_steps, self.learner.updates, record)

    # -- checkpoints ------------------------------------------------------------------

    def checkpoint(self) -> Path:
        """Write a checkpoint now (between iterations)."""
        state = self._state()  # (the source syncs the run's counters here)
        replay = self.source.replay() if self.cfg.checkpoint_replay else None
        path = save_checkpoint(self.run_dir, self.source.checkpoint_step(self), state, replay)
        self.logger.flush()
        return path

    def _state(self) -> dict[str, Any]:
        acting = self.source.state(self)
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
            **acting,
        }

    def _restore(self, checkpoint: Path) -> dict[str, Any]:
        """Load a checkpoint into the learner and the source; its state. Raises CheckpointError
        (and changes nothing that a fallback would not overwrite) when any of its files cannot be read."""
        state = load_state(checkpoint)
        try:
            self.learner.load_state_dict(state["learner"])
        except (KeyError, RuntimeError, ValueError) as exc:
            raise CheckpointError(f"{checkpoint / 'state.pt'} does not fit this run's networks ({first_line(exc)})") from exc
        self.source.restore(self, state, checkpoint)
        return state

    def _maybe_milestone(self) -> None:
        """Keep the state at every ``milestone_every_steps`` boundary crossed (between iterations)."""
        every = self.cfg.milestone_every_steps
        if every and self.env_steps // every > self._milestones_done:
            save_milestone(self.run_dir, self.env_steps, self._state())
            self._milestones_done = self.env_steps // every

    # -- the frame --------------------------------------------------------------------

    def _on_sigint(self, signum: int, frame: object) -> None:
        if self._stop:
            raise KeyboardInterrupt
        self._stop = True
        log.warning("interrupt: checkpointing and stopping (press Ctrl-C again to abort)")

    @contextlib.contextmanager
    def _running(self) -> Iterator[tqdm]:
        """The frame of the loop: Ctrl-C asks it to stop, a progress bar over env steps; on
        the way out the bar closes, the handler is restored, logs are flushed."""
        main = threading.current_thread() is threading.main_thread()  # signal handlers live in the main thread only
        previous = signal.signal(signal.SIGINT, self._on_sigint) if main else None
        bar = tqdm(
            total=self.cfg.total_env_steps,
            initial=self.env_steps,
            unit="step",
            dynamic_ncols=True,
            disable=not self.progress or self.source.own_progress,
            desc="train",
        )
        try:
            yield bar
        finally:
            bar.close()
            if main:
                signal.signal(signal.SIGINT, previous)
            self.logger.flush()

    def _summary(self, **extra: Any) -> dict[str, Any]:
        wall = max(self.logger.wall_s, 1e-9)
        return {
            "run_dir": str(self.run_dir),
            "env_steps": self.env_steps,
            "episodes": self.episodes,
            "updates": self.learner.updates,
            "wall_s": self.logger.wall_s,
            "acting_s": self.acting_s,
            "learning_s": self.learning_s,
            "acting_share": self.acting_s / wall,
            "learning_share": self.learning_s / wall,
            # each part's own rate (per second spent acting, per second spent learning) ...
            "env_steps_per_s": self.env_steps / max(self.acting_s, 1e-9),
            "updates_per_s": self.learner.updates / max(self.learning_s, 1e-9) if self.learner.updates else 0.0,
            # ... and the run's, over its wall time (counted across resumes)
            "env_steps_per_wall_s": self.env_steps / wall,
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
        """Release the source's environments and processes and the log files."""
        self.source.close()
        self.logger.close()
