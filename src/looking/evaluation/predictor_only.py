"""Training the predictor alone on a camera that does not learn (fixed or random views).

This is how the Blind baseline (camera looking away), the Oracle sweep (fixed poses
looking at the hand) and fixed-camera studies train their predictors: collect episodes
with a non-learning camera policy, then fit the predictor on them.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import trange

from looking.config import RunConfig, config_to_dict, run_config_from_dict
from looking.env.gym import LookAtEnv
from looking.errors import CheckpointError
from looking.evaluation.metrics import episode_metrics
from looking.learner import Learner
from looking.machine import resolve_device
from looking.replay import DeviceReplay, Replay
from looking.training.actor import Actor, run_episode
from looking.training.checkpoint import (
    RunLock,
    latest_checkpoint,
    load_replay,
    load_state,
    save_checkpoint,
    write_atomic,
    write_atomic_text,
)

log = logging.getLogger(__name__)


def _normalized(job: dict[str, Any]) -> dict[str, Any]:
    """A stored ``job.json`` as this version writes it: a config field added since the job
    started reads back at its default, so the job still continues (a field whose value
    differs, or one this version lacks, still makes it another job)."""
    try:
        config = config_to_dict(run_config_from_dict(job["config"]))
    except (KeyError, TypeError, ValueError):
        return job  # unreadable: compares unequal, so the directory is refused
    return json.loads(json.dumps({**job, "config": config}))


class _Resumable:
    """A predictor-only job's progress kept in ``state_dir``, so that the same job run
    again continues where it stopped (bit for bit, on one CPU and install).

    ``job.json`` names the job (its config, episodes, updates, seed, camera policy); a
    directory holding another job is refused. During the collection a checkpoint holds
    the episodes so far (``checkpoints/step_N/replay.npz``) and the generators' states at
    the last complete episode; once collected, the episodes are written once to
    ``replay.npz`` and the fit's checkpoints hold only the learner, the sampler and torch's
    generator. A checkpoint is written every ``every_s`` seconds and when Ctrl-C (SIGINT)
    asks the job to stop; a second Ctrl-C aborts at once.
    """

    def __init__(self, state_dir: Path, fingerprint: dict[str, Any], every_s: float) -> None:
        self.dir = Path(state_dir)
        self.fingerprint = json.loads(json.dumps(fingerprint))  # as job.json reads back
        self.every_s = float(every_s)
        self.stop = False
        self._last = time.monotonic()
        self._boundary: dict[str, Any] = {}

    def claim(self) -> None:
        """Write ``job.json``, or check that the directory's job is this one."""
        path = self.dir / "job.json"
        if path.exists():
            if _normalized(json.loads(path.read_text())) != self.fingerprint:
                raise CheckpointError(f"{self.dir} holds a predictor job with other settings; remove it to start this one again")
        else:
            write_atomic_text(path, json.dumps(self.fingerprint))

    def on_sigint(self, signum: int, frame: object) -> None:
        if self.stop:
            raise KeyboardInterrupt
        self.stop = True
        log.warning("interrupt: checkpointing the predictor job in %s and stopping (press Ctrl-C again to abort)", self.dir)

    def mark_boundary(self, env: LookAtEnv, actor: Actor) -> None:
        """Remember the generators' states between two episodes (where a collection resumes)."""
        self._boundary = {
            "env_rng": json.dumps(env.np_random.bit_generator.state),
            "actor_rng": json.dumps(actor.rng.bit_generator.state),
            "torch_rng": torch.get_rng_state(),
        }

    def due(self) -> bool:
        return self.stop or time.monotonic() - self._last >= self.every_s

    def save(self, phase: str, episodes: int, updates: int, learner: Learner, replay: Replay) -> None:
        """Checkpoint the job: ``phase`` collect (with the episodes so far) or fit."""
        # a collection resumes from its last episode boundary's generators, a fit from now
        generators = self._boundary if phase == "collect" else {"torch_rng": torch.get_rng_state()}
        state = {
            "learner": learner.state_dict(),
            "phase": phase,
            "episodes": episodes,
            "updates": updates,
            "sampling": json.dumps(replay.sampling_state()),
            **generators,
        }
        save_checkpoint(self.dir, episodes + updates, state, replay if phase == "collect" else None)
        self._last = time.monotonic()

    def collected(self, episodes: int, learner: Learner, replay: Replay) -> None:
        """The collection is complete: its episodes to ``replay.npz``, then the fit's first checkpoint."""
        write_atomic(self.dir / "replay.npz", replay.save)
        self.save("fit", episodes, 0, learner, replay)

    def restore(self, env: LookAtEnv, actor: Actor, learner: Learner, replay: Replay) -> tuple[int, int]:
        """Continue from the newest checkpoint: (episodes collected, updates done); (0, 0) if none."""
        ckpt = latest_checkpoint(self.dir)
        if ckpt is None:
            return 0, 0
        state = load_state(ckpt)
        learner.load_state_dict(state["learner"])
        load_replay(replay, ckpt / "replay.npz" if state["phase"] == "collect" else self.dir / "replay.npz")
        replay.restore_sampling_state(json.loads(state["sampling"]))
        torch.set_rng_state(state["torch_rng"])
        if state["phase"] == "collect":
            env.np_random.bit_generator.state = json.loads(state["env_rng"])
            actor.rng.bit_generator.state = json.loads(state["actor_rng"])
        log.info(
            "continuing the predictor job in %s: %d episodes collected, %d updates done", self.dir, state["episodes"], state["updates"]
        )
        return int(state["episodes"]), int(state["updates"])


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

    ``state_dir``: keep the job's progress there (checkpoints every ``checkpoint_every_s``
    seconds and on Ctrl-C, which then raises KeyboardInterrupt), so that the same call again
    continues where it stopped and returns the same predictor as an uninterrupted job; the
    caller removes the directory once its result is written. The CPU backend only: a warp
    job runs from the start again (it says so).
    """
    torch.manual_seed(seed)
    device = resolve_device(cfg.device)  # before building anything: a bad device fails at once
    capacity = max(episodes * (cfg.env.steps_per_episode + 1), 100)
    S = len(cfg.env.target_sensors)
    if cfg.backend == "warp":  # the worlds of a warp run, its images, its device replay
        from looking.env.vector import make_vec_env
        from looking.training.actor import BatchedActor, run_vector_episodes

        if state_dir is not None:
            log.warning("a warp predictor job keeps no checkpoints: an interrupted one starts again from its collection")
        worlds = min(cfg.num_worlds, episodes)
        venv = make_vec_env(cfg.env, worlds, backend="warp", device=str(device))
        learner = Learner(cfg, venv.sensors.bounds, device=device)
        shape = venv.single_observation_space["image"].shape
        replay: Replay = DeviceReplay(capacity, shape, S, cfg.agent.n_step, seed=seed, device=device)  # worlds <= episodes
        actor = BatchedActor(learner.agent, 0.0, torch.Generator(device=device).manual_seed(seed), policy=camera_policy)
        for i in trange(-(-episodes // worlds), desc=f"{desc}: collect", unit="batch", disable=not progress):
            batch = run_vector_episodes(venv, actor, explore=False, seed=seed if i == 0 else None)
            replay.add_episodes(batch.frames, batch.sensors, batch.actions, batch.targets, 0)
        venv.close()
        _fit(learner, replay, cfg, 0, updates, progress, desc, after_update, None)
        return learner
    if state_dir is None:
        return _cpu_job(cfg, episodes, updates, seed, camera_policy, progress, desc, after_update, device, capacity, None)
    fingerprint = {"config": config_to_dict(cfg), "episodes": episodes, "updates": updates, "seed": seed, "camera_policy": camera_policy}
    job = _Resumable(Path(state_dir), fingerprint, checkpoint_every_s)
    with RunLock(job.dir):
        job.claim()
        main = threading.current_thread() is threading.main_thread()  # signal handlers live in the main thread only
        previous = signal.signal(signal.SIGINT, job.on_sigint) if main else None
        try:
            return _cpu_job(cfg, episodes, updates, seed, camera_policy, progress, desc, after_update, device, capacity, job)
        finally:
            if main:
                signal.signal(signal.SIGINT, previous)


def _cpu_job(
    cfg: RunConfig,
    episodes: int,
    updates: int,
    seed: int,
    camera_policy: str,
    progress: bool,
    desc: str,
    after_update: Callable[[int, Learner], None] | None,
    device: torch.device,
    capacity: int,
    job: _Resumable | None,
) -> Learner:
    """Collect and fit on the CPU backend, continuing ``job``'s checkpoint where it has one."""
    env = LookAtEnv(cfg.env)
    learner = Learner(cfg, env.task.sensors.bounds, device=device)
    replay = Replay(capacity, env.observation_space["image"].shape, len(cfg.env.target_sensors), cfg.agent.n_step, seed=seed)
    actor = Actor(learner.agent, len(cfg.env.target_sensors), 0.0, np.random.default_rng(seed), policy=camera_policy)
    env.reset(seed=seed)
    collected, done = job.restore(env, actor, learner, replay) if job else (0, 0)
    try:
        if collected < episodes:
            if job:
                job.mark_boundary(env, actor)
            for i in trange(
                collected, episodes, initial=collected, total=episodes, desc=f"{desc}: collect", unit="episode", disable=not progress
            ):
                replay.add_episode(run_episode(env, actor, explore=False)[0])
                if job:
                    job.mark_boundary(env, actor)
                    if i + 1 < episodes and job.due():
                        job.save("collect", i + 1, 0, learner, replay)
                        _stop_if_asked(job)
            if job:
                job.collected(episodes, learner, replay)
                _stop_if_asked(job)
    finally:
        env.close()
    _fit(learner, replay, cfg, done, updates, progress, desc, after_update, job, episodes)
    return learner


def _stop_if_asked(job: _Resumable) -> None:
    if job.stop:
        raise KeyboardInterrupt(f"the predictor job in {job.dir} was interrupted; run the same command again to continue it")


def _fit(
    learner: Learner,
    replay: Replay,
    cfg: RunConfig,
    done: int,
    updates: int,
    progress: bool,
    desc: str,
    after_update: Callable[[int, Learner], None] | None,
    job: _Resumable | None,
    episodes: int = 0,
) -> None:
    """Predictor updates ``done`` .. ``updates`` on ``replay`` (checkpointing ``job``)."""
    bar = trange(done, updates, initial=done, total=updates, desc=f"{desc}: fit", unit="update", disable=not progress, mininterval=2.0)
    for i in bar:
        metrics = learner.predictor_step(replay.sample(cfg.replay.batch_size))
        if progress and i % 200 == 0:
            bar.set_postfix(pred=f"{metrics['predictor_loss']:.3g}")
        if after_update is not None:
            after_update(i + 1, learner)
        if job and i + 1 < updates and job.due():
            job.save("fit", episodes, i + 1, learner, replay)
            _stop_if_asked(job)


def compare_views(
    cfg: RunConfig,
    poses: dict[str, tuple[float, float, float, float] | None],
    episodes: int,
    updates: int,
    eval_episodes: int,
    seed: int = 0,
    eval_seed: int = 123,
    close_m: float = 0.6,
) -> dict[str, Any]:
    """Predictors trained alone on different camera views, scored on the same hand motions.

    For each name in ``poses`` (a fixed camera pose, or None for the Random baseline's
    random still views), fit a predictor with :func:`train_predictor_only` and score it on
    ``eval_episodes`` held-out episodes. Every method trains on episodes of seed ``seed``
    and is scored on episodes of seed ``eval_seed``: the camera pose is drawn from the RNG
    whether or not it is used, so the hand's motion, the box and the lighting are the same
    episode by episode across methods, and the differences are paired.

    Returns ``{"per_method": {name: {"end_L": [...], "mean_L": [...], "end_KL": [...],
    "mean_KL": [...]}}, "summary": {name: {same keys: mean}}, "paired": {"A-B": {"mean",
    "se"}} (end_L differences, every pair; L in the paper's cross-entropy unit),
    "hand_motion_paired": bool, "strata": {...}}``. With a random-view method in ``poses``,
    ``strata`` splits its evaluation episodes by whether the target was in view and closer
    than ``close_m`` at the episode's end (the views that could inform its predictor) and
    gives every method's mean end_L on each part.
    """
    target = cfg.env.target_sensors[0]
    per_method: dict[str, dict[str, list[float]]] = {}
    sensors_by_method: dict[str, list[np.ndarray]] = {}
    informative: list[bool] | None = None
    for name, pose in poses.items():
        method_cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, camera_pose=pose))
        learner = train_predictor_only(method_cfg, episodes, updates, seed=seed)
        env = LookAtEnv(method_cfg.env)
        actor = Actor(learner.agent, len(cfg.env.target_sensors), 0.0, np.random.default_rng(seed), policy="zero")
        env.reset(seed=eval_seed)
        rec: dict[str, list[float]] = {"end_L": [], "mean_L": [], "end_KL": [], "mean_KL": []}
        sensors_by_method[name] = []
        flags = []
        for _ in range(eval_episodes):
            episode, traj = run_episode(env, actor, explore=False, options={"target_index": 0})
            m = episode_metrics(learner, episode)
            for key in rec:
                rec[key].append(m[key])
            sensors_by_method[name].append(episode.sensors)
            target_pos = env.task.sensors.locations(env.task.data)[0]
            flags.append(bool(traj.target_visible[-1][0]) and float(np.linalg.norm(traj.camera_pos[-1] - target_pos)) < close_m)
        env.close()
        per_method[name] = rec
        if pose is None:
            informative = flags
    names = list(poses)
    first = sensors_by_method[names[0]]
    hand_motion_paired = all(np.array_equal(first[i], sensors_by_method[n][i]) for n in names[1:] for i in range(eval_episodes))
    paired = {}
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            diff = np.asarray(per_method[a]["end_L"]) - np.asarray(per_method[b]["end_L"])
            paired[f"{a}-{b}"] = {
                "mean": float(diff.mean()),
                "se": float(diff.std(ddof=1) / np.sqrt(len(diff))) if len(diff) > 1 else float("nan"),
            }
    strata: dict[str, Any] = {}
    if informative is not None:
        mask = np.asarray(informative)
        strata = {"close_m": close_m, "informative_fraction": float(mask.mean())}
        for part, sel in (("informative", mask), ("uninformative", ~mask)):
            strata[part] = {n: float(np.mean(np.asarray(per_method[n]["end_L"])[sel])) if sel.any() else None for n in names}
    return {
        "target": target,
        "episodes": episodes,
        "updates": updates,
        "eval_episodes": eval_episodes,
        "per_method": per_method,
        "summary": {n: {k: float(np.mean(v)) for k, v in rec.items()} for n, rec in per_method.items()},
        "paired": paired,
        "hand_motion_paired": hand_motion_paired,
        "strata": strata,
    }
