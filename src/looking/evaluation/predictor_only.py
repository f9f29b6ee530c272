"""Training the predictor alone on a camera that does not learn (fixed or random views).

This is how the Blind baseline (camera looking away), the Oracle sweep (fixed poses
looking at the hand) and fixed-camera studies train their predictors: collect episodes
with a non-learning camera policy, then fit the predictor on them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from tqdm import trange

from looking.config import RunConfig
from looking.env.gym import LookAtEnv
from looking.learner import Learner
from looking.replay import DeviceReplay, Replay
from looking.training.actor import Actor, run_episode
from looking.training.loop import episode_metrics, resolve_device


def train_predictor_only(
    cfg: RunConfig,
    episodes: int,
    updates: int,
    seed: int = 0,
    camera_policy: str = "zero",
    progress: bool = False,
    desc: str = "predictor",
    after_update: Callable[[int, Learner], None] | None = None,
) -> Learner:
    """Fit a predictor on ``episodes`` episodes of ``camera_policy`` (zero: hold still).

    Uses ``cfg.replay.batch_size``, ``cfg.predictor`` and the learner device ``cfg.device``
    (so on a GPU machine the Blind and Oracle predictors train where Ours does); the agent
    is never trained. ``progress``: bars for the collection and the fit (at a preset's full
    budget each takes most of an hour on a CPU core), labelled ``desc``. ``after_update``:
    called with the number of updates done and the learner after each update (a learning
    curve from one collection: evaluate at chosen counts).
    """
    torch.manual_seed(seed)
    device = resolve_device(cfg.device)  # before building anything: a bad device fails at once
    capacity = max(episodes * (cfg.env.steps_per_episode + 1), 100)
    S = len(cfg.env.target_sensors)
    if cfg.backend == "warp":  # the worlds of a warp run, its images, its device replay
        from looking.env.vector import make_vec_env
        from looking.training.actor import BatchedActor, run_vector_episodes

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
    else:
        env = LookAtEnv(cfg.env)
        learner = Learner(cfg, env.task.sensors.bounds, device=device)
        replay = Replay(capacity, env.observation_space["image"].shape, S, cfg.agent.n_step, seed=seed)
        cpu_actor = Actor(learner.agent, S, 0.0, np.random.default_rng(seed), policy=camera_policy)
        env.reset(seed=seed)
        for _ in trange(episodes, desc=f"{desc}: collect", unit="episode", disable=not progress):
            replay.add_episode(run_episode(env, cpu_actor, explore=False)[0])
        env.close()
    bar = trange(updates, desc=f"{desc}: fit", unit="update", disable=not progress, mininterval=2.0)
    for i in bar:
        metrics = learner.predictor_step(replay.sample(cfg.replay.batch_size))
        if progress and i % 200 == 0:
            bar.set_postfix(pred=f"{metrics['predictor_loss']:.3g}")
        if after_update is not None:
            after_update(i + 1, learner)
    return learner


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
