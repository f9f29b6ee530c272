"""Training the predictor alone on a camera that does not learn (fixed or random views).

This is how the Blind baseline (camera looking away), the Oracle sweep (fixed poses
looking at the hand) and fixed-camera studies train their predictors: collect episodes
with a non-learning camera policy, then fit the predictor on them.
"""

from __future__ import annotations

import numpy as np
import torch

from looking.actor import Actor, run_episode
from looking.config import RunConfig
from looking.env.gym import LookAtEnv
from looking.learner import Learner
from looking.replay import Replay


def train_predictor_only(cfg: RunConfig, episodes: int, updates: int, seed: int = 0, camera_policy: str = "zero") -> Learner:
    """Fit a predictor on ``episodes`` episodes of ``camera_policy`` (zero: hold still).

    Uses ``cfg.replay.batch_size`` and ``cfg.predictor``; the agent is never trained.
    """
    torch.manual_seed(seed)
    env = LookAtEnv(cfg.env)
    learner = Learner(cfg, env.task.sensors.bounds, device="cpu")
    replay = Replay(
        max(episodes * (cfg.env.steps_per_episode + 1), 100),
        env.observation_space["image"].shape,
        len(cfg.env.target_sensors),
        cfg.agent.n_step,
        seed=seed,
    )
    actor = Actor(learner.agent, len(cfg.env.target_sensors), 0.0, np.random.default_rng(seed), policy=camera_policy)
    env.reset(seed=seed)
    for _ in range(episodes):
        replay.add_episode(run_episode(env, actor, explore=False)[0])
    env.close()
    for _ in range(updates):
        learner.predictor_step(replay.sample(cfg.replay.batch_size))
    return learner
