"""Training the predictor alone on a camera that does not learn (fixed or random views).

This is how the Blind baseline (camera looking away), the Oracle sweep (fixed poses looking at
the hand) and fixed-camera studies train their predictors: collect episodes with a
non-learning camera policy, then fit the predictor on them. A job is a run of the one loop
(:class:`~looking.training.loop.Run`) with :class:`PredictorJob` as its acting source, so it
has a run's checkpoints, resume, Ctrl-C, lock and logs.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm, trange

from looking.config import RunConfig, config_to_dict, run_config_from_dict
from looking.env.gym import LookAtEnv
from looking.errors import CheckpointError
from looking.learner import Learner
from looking.machine import resolve_device
from looking.replay import Batch, DeviceReplay, Replay
from looking.training.actor import Actor, run_episode
from looking.training.checkpoint import RunLock, checkpoints, load_replay, write_atomic, write_atomic_text
from looking.training.loop import Acted, LocalReplay, Run

log = logging.getLogger(__name__)

#: Predictor updates per iteration of the loop: between two chunks the run checkpoints when due.
FIT_CHUNK = 200


def _normalized(job: dict[str, Any]) -> dict[str, Any]:
    """A stored ``job.json`` as this version writes it: a config field added since the job
    started reads back at its default, so the job still continues (a field whose value
    differs, or one this version lacks, still makes it another job)."""
    try:
        config = config_to_dict(run_config_from_dict(job["config"]))
    except (KeyError, TypeError, ValueError):
        return job  # unreadable: compares unequal, so the directory is refused
    return json.loads(json.dumps({**job, "config": config}))


def claim(job_dir: Path, fingerprint: dict[str, Any]) -> None:
    """Write ``job_dir/job.json`` naming the job (its config, episodes, updates, seed, camera
    policy), or check that the directory's job is this one: a directory holding another job is
    refused, so a rerun with other settings never continues the wrong job."""
    path = Path(job_dir) / "job.json"
    fingerprint = json.loads(json.dumps(fingerprint))  # as job.json reads back
    if path.exists():
        if _normalized(json.loads(path.read_text())) != fingerprint:
            raise CheckpointError(f"{job_dir} holds a predictor job with other settings; remove it to start this one again")
    else:
        write_atomic_text(path, json.dumps(fingerprint))


class _Linked:
    """A checkpoint's replay during the fit: a hard link to the collection written once
    (``JOB/replay.npz``, about a GB at a preset's budget), not a copy of it."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def save(self, path: Path) -> None:
        try:
            os.link(self.path, path)
        except OSError:  # a filesystem without hard links
            shutil.copyfile(self.path, path)


class PredictorJob(LocalReplay):
    """The acting source of a predictor-only job: ``episodes`` episodes played by a camera
    policy that does not learn (``zero``: hold still; ``random``), one per iteration, then
    ``updates`` predictor updates on them, :data:`FIT_CHUNK` per iteration.

    Args:
        cfg: the job's config (its ``seed`` seeds the networks, the resets, the camera policy and the sampler).
        episodes, updates, camera_policy: the job.
        job_dir: where the collection is written once it is complete.
        progress, desc: bars for the collection and the fit, labelled ``desc``.
        after_update: called with the updates done and the learner after each update.
    """

    predictor_only = True
    own_progress = True

    def __init__(
        self,
        cfg: RunConfig,
        episodes: int,
        updates: int,
        camera_policy: str,
        job_dir: Path,
        progress: bool = False,
        desc: str = "predictor",
        after_update: Callable[[int, Learner], None] | None = None,
    ) -> None:
        self.cfg, self.episodes, self.updates, self.camera_policy = cfg, episodes, updates, camera_policy
        self.job_dir, self.progress, self.desc, self.callback = Path(job_dir), progress, desc, after_update
        self.env = LookAtEnv(cfg.env)
        self.frame_shape = self.env.observation_space["image"].shape
        self.sensor_bounds = self.env.task.sensors.bounds
        capacity = max(episodes * (cfg.env.steps_per_episode + 1), 100)
        self.replay_buffer = Replay(capacity, self.frame_shape, len(cfg.env.target_sensors), cfg.agent.n_step, seed=cfg.seed)
        self.actor_rng = np.random.default_rng(cfg.seed)
        self.collected = self.fitted = 0
        self.actor: Actor | None = None
        self._bar: tqdm | None = None
        self._chunk_end = 0

    @property
    def collection(self) -> Path:
        """The complete collection, written once before the fit."""
        return self.job_dir / "replay.npz"

    def start(self, run: Run, resumed: bool) -> None:
        self.actor = Actor(run.learner.agent, len(self.cfg.env.target_sensors), 0.0, self.actor_rng, policy=self.camera_policy)
        if not resumed and self.collection.exists():
            # A complete collection and no checkpoint: one collected elsewhere (the still rows
            # of one hand, :mod:`looking.evaluation.still_rows`) or a job killed just after
            # writing it. The fit starts from it as it would have after collecting.
            load_replay(self.replay_buffer, self.collection)
            self.collected = self.episodes
        elif not resumed:
            self.env.reset(seed=self.cfg.seed)
        if self.collected < self.episodes:
            self._bar = tqdm(
                total=self.episodes, initial=self.collected, desc=f"{self.desc}: collect", unit="episode", disable=not self.progress
            )
        else:
            self._fit_bar()

    def _fit_bar(self) -> None:
        self._bar = tqdm(
            total=self.updates, initial=self.fitted, desc=f"{self.desc}: fit", unit="update", disable=not self.progress, mininterval=2.0
        )

    def act(self, run: Run) -> Acted:
        if self.collected >= self.episodes:  # fitting: this iteration's chunk of updates
            self._chunk_end = self.fitted + FIT_CHUNK
            return Acted()
        t0 = time.perf_counter()
        episode, _ = run_episode(self.env, self.actor, explore=False)
        self.replay_buffer.add_episode(episode)
        self.collected += 1
        self._bar.update(1)
        if self.collected == self.episodes:  # the collection is complete: written once, then the fit
            write_atomic(self.collection, self.replay_buffer.save)
            self._bar.close()
            self._fit_bar()
        return Acted(episode.num_transitions, 1, time.perf_counter() - t0)

    def batch(self, run: Run) -> tuple[Batch, dict[str, float]] | None:
        """A batch of the collection, up to the iteration's chunk (and none once Ctrl-C asked to stop)."""
        if self.collected < self.episodes or self.fitted >= min(self.updates, self._chunk_end) or run._stop:
            return None
        return self.replay_buffer.sample(self.cfg.replay.batch_size), {}

    def after_update(self, run: Run) -> None:
        self.fitted += 1
        if self._bar is not None:
            self._bar.update(1)
        if self.callback is not None:
            self.callback(self.fitted, run.learner)

    def done(self, run: Run) -> bool:
        return self.collected >= self.episodes and self.fitted >= self.updates

    def state(self, run: Run) -> dict[str, Any]:
        return {
            "phase": "collect" if self.collected < self.episodes else "fit",
            "collected": self.collected,
            "fitted": self.fitted,
            "env_rng": json.dumps(self.env.np_random.bit_generator.state),
            "actor_rng": json.dumps(self.actor_rng.bit_generator.state),
            "sampling": json.dumps(self.replay_buffer.sampling_state()),
        }

    def restore(self, run: Run, state: dict[str, Any], checkpoint: Path) -> None:
        super().restore(run, state, checkpoint)
        self.replay_buffer.restore_sampling_state(json.loads(state["sampling"]))
        self.collected, self.fitted = int(state["collected"]), int(state["fitted"])
        self.env.reset(seed=0)  # creates the generator; its state is replaced next
        self.env.np_random.bit_generator.state = json.loads(state["env_rng"])
        self.actor_rng.bit_generator.state = json.loads(state["actor_rng"])
        log.info("continuing the predictor job in %s: %d episodes collected, %d updates done", self.job_dir, self.collected, self.fitted)

    def replay(self) -> Any:
        return self.replay_buffer if self.collected < self.episodes else _Linked(self.collection)

    def checkpoint_step(self, run: Run) -> int:
        return self.collected + self.fitted

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        self.env.close()


def train_predictor_only(
    cfg: RunConfig,
    episodes: int,
    updates: int,
    seed: int = 0,
    camera_policy: str = "zero",
    progress: bool = False,
    desc: str = "predictor",
    after_update: Callable[[int, Learner], None] | None = None,
    state_dir: Path | None = None,
    checkpoint_every_s: float = 300.0,
) -> Learner:
    """Fit a predictor on ``episodes`` episodes of ``camera_policy`` (zero: hold still).

    Uses ``cfg.replay.batch_size``, ``cfg.predictor`` and the learner device ``cfg.device``
    (so on a GPU machine the Blind and Oracle predictors train where Ours does); the agent
    is never trained. ``progress``: bars for the collection and the fit (at a preset's full
    budget each takes most of an hour on a CPU core), labelled ``desc``. ``after_update``:
    called with the number of updates done and the learner after each update (a learning
    curve from one collection: evaluate at chosen counts).

    ``state_dir``: the job's run directory (checkpoints every ``checkpoint_every_s`` seconds
    and on Ctrl-C, which then raises KeyboardInterrupt), so that the same call again continues
    where it stopped and returns the same predictor as an uninterrupted job; the caller removes
    the directory once its result is written. None: a temporary directory. The warp backend
    collects on its worlds and keeps no checkpoints (an interrupted job starts again; it says so).
    """
    job_cfg = dataclasses.replace(cfg, seed=seed, milestone_every_steps=0, checkpoint_every_s=checkpoint_every_s, checkpoint_replay=True)
    if cfg.backend == "warp":
        return _warp_job(job_cfg, episodes, updates, camera_policy, progress, desc, after_update, state_dir)
    resolve_device(cfg.device)  # before anything is written: a bad device fails at once
    if state_dir is None:
        with tempfile.TemporaryDirectory(prefix="predictor-job-") as tmp:
            return _job(job_cfg, episodes, updates, camera_policy, progress, desc, after_update, Path(tmp))
    fingerprint = {"config": config_to_dict(cfg), "episodes": episodes, "updates": updates, "seed": seed, "camera_policy": camera_policy}
    job_dir = Path(state_dir)
    with RunLock(job_dir):
        claim(job_dir, fingerprint)
        return _job(job_cfg, episodes, updates, camera_policy, progress, desc, after_update, job_dir)


def _job(
    cfg: RunConfig,
    episodes: int,
    updates: int,
    camera_policy: str,
    progress: bool,
    desc: str,
    after_update: Callable[[int, Learner], None] | None,
    job_dir: Path,
) -> Learner:
    """The job as a run of the one loop in ``job_dir``, continued from its newest checkpoint."""
    found = checkpoints(job_dir)

    def source(run_cfg: RunConfig, device: torch.device) -> PredictorJob:
        return PredictorJob(run_cfg, episodes, updates, camera_policy, job_dir, progress, desc, after_update)

    run = Run(cfg, job_dir, found[0] if found else None, source, progress=False)
    try:
        summary = run.run()
    finally:
        run.close()
    if summary["stopped_early"]:
        raise KeyboardInterrupt(f"the predictor job in {job_dir} was interrupted; run the same command again to continue it")
    return run.learner


def _warp_job(
    cfg: RunConfig,
    episodes: int,
    updates: int,
    camera_policy: str,
    progress: bool,
    desc: str,
    after_update: Callable[[int, Learner], None] | None,
    state_dir: Path | None,
) -> Learner:
    """The job on the warp backend's worlds, in memory, with no checkpoints."""
    from looking.env.vector import make_vec_env
    from looking.training.actor import BatchedActor, run_vector_episodes

    if state_dir is not None:
        log.warning("a warp predictor job keeps no checkpoints: an interrupted one starts again from its collection")
    torch.manual_seed(cfg.seed)
    device = resolve_device(cfg.device)
    worlds = min(cfg.num_worlds, episodes)
    venv = make_vec_env(cfg.env, worlds, backend="warp", device=str(device))
    learner = Learner(cfg, venv.sensors.bounds, device=device)
    capacity = max(episodes * (cfg.env.steps_per_episode + 1), 100)
    shape = venv.single_observation_space["image"].shape
    replay = DeviceReplay(capacity, shape, len(cfg.env.target_sensors), cfg.agent.n_step, seed=cfg.seed, device=device)
    actor = BatchedActor(learner.agent, 0.0, torch.Generator(device=device).manual_seed(cfg.seed), policy=camera_policy)
    for i in trange(-(-episodes // worlds), desc=f"{desc}: collect", unit="batch", disable=not progress):
        batch = run_vector_episodes(venv, actor, explore=False, seed=cfg.seed if i == 0 else None)
        replay.add_episodes(batch.frames, batch.sensors, batch.actions, batch.targets, 0)
    venv.close()
    for i in trange(updates, desc=f"{desc}: fit", unit="update", disable=not progress, mininterval=2.0):
        learner.predictor_step(replay.sample(cfg.replay.batch_size))
        if after_update is not None:
            after_update(i + 1, learner)
    return learner
