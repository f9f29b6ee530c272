"""Which Table 1 method a training run is, and the run configuration of each method.

Kept apart from :mod:`looking.evaluation.baselines` (which trains and evaluates them) so
that evaluation code can name a run's method without importing the baselines' trainers.
"""

from __future__ import annotations

import dataclasses

from looking.config import RunConfig
from looking.errors import ConfigError

METHODS = ("blind", "random", "geometric", "ours", "oracle")
#: Methods that are training runs of the whole system (the rest train a predictor alone).
TRAINED_METHODS = ("random", "geometric", "ours")


def method_config(method: str, base: RunConfig, camera: str, seed: int) -> RunConfig:
    """The run configuration of a training-run method (``random``, ``geometric``, ``ours``)."""
    if method not in TRAINED_METHODS:
        raise ConfigError(f"method={method!r} is not a training run; allowed {', '.join(TRAINED_METHODS)}")
    env = base.env.replace(camera=dataclasses.replace(base.env.camera, kind=camera))
    agent = base.agent
    if method in ("random", "geometric"):
        agent = dataclasses.replace(agent, policy_lr=0.0, critic_lr=0.0)
    if method == "geometric":
        env = env.replace(yaw_control="look_at_hand")
    return dataclasses.replace(base, env=env, agent=agent, seed=seed)


def method_of(cfg: RunConfig) -> str:
    """Which Table 1 method a training run's config is."""
    if cfg.env.yaw_control == "look_at_hand":
        return "geometric"
    if cfg.agent.policy_lr == 0.0 and cfg.agent.critic_lr == 0.0:
        return "random"
    return "ours"
