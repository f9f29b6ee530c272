"""Learning actually happens (marked slow; CI still runs them)."""

from __future__ import annotations

import pytest
import torch

from looking.bench.toy import run_toy

pytestmark = pytest.mark.slow


@pytest.mark.timeout(1200)
def test_d4pg_solves_the_toy_problem():
    torch.set_num_threads(1)
    result = run_toy(n_step=1, updates=1000, seed=0)
    assert result["random_error"] > 0.4  # the problem is not trivial
    assert result["final_error"] < 0.15, result


@pytest.mark.timeout(1800)  # about 95 s on an idle 2-core machine; a loaded one is far slower
def test_predictor_learns_more_from_a_camera_looking_at_the_hand():
    """A predictor trained on a fixed camera looking at the hand beats one whose camera looks
    away (which can only learn the sensor's prior), on wrist flexion, on held-out episodes."""
    import math

    import numpy as np

    from looking.actor import Actor
    from looking.config import AgentConfig, CameraConfig, EnvConfig, PredictorConfig, ReplayConfig, RunConfig
    from looking.env.gym import LookAtEnv
    from looking.evaluation.predictor_only import train_predictor_only
    from looking.evaluation.rollouts import evaluate_policy

    torch.set_num_threads(2)
    mean_l = {}
    for name, yaw in (("look", 0.0), ("away", math.pi)):
        # side view at 0.28 m, along the wrist's flexion axis
        env_cfg = EnvConfig(camera=CameraConfig(kind="conventional"), camera_pose=(0.0, 0.35, 0.28, yaw), target_sensors=("wrist_flexion",))
        cfg = RunConfig(
            env=env_cfg,
            predictor=PredictorConfig(learning_rate=3e-4, torso_channels=(8, 16, 16), mlp=(128,)),
            agent=AgentConfig(n_step=1, torso_channels=(4,), policy_mlp=(8,), critic_mlp=(8,)),
            replay=ReplayConfig(capacity=10_000, batch_size=32, min_size=100),
        )
        learner = train_predictor_only(cfg, episodes=100, updates=800, seed=0)
        env = LookAtEnv(env_cfg)
        actor = Actor(learner.agent, 1, 0.0, np.random.default_rng(1), policy="zero")
        mean_l[name] = evaluate_policy(learner, env, actor, episodes_per_target=12, seed=123)["summary"]["wrist_flexion"]["mean_L"]
        env.close()
    # measured on the development machine: look 1.05, away 1.26 (the prior)
    assert mean_l["look"] < mean_l["away"] - 0.08, mean_l
