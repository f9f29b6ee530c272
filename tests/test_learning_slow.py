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


@pytest.mark.timeout(1800)  # about 2.5 min on an idle 2-core machine; a loaded one is far slower
def test_oracle_beats_random_and_blind_on_wrist_flexion():
    """The Table 1 bounds from predictors trained alone on held-out episodes: the Oracle
    (a fixed camera looking at the hand) beats Random (random still views) and Blind (a
    camera looking away, which can only learn the prior) on wrist flexion."""
    import numpy as np

    from looking.actor import Actor
    from looking.config import AgentConfig, CameraConfig, EnvConfig, PredictorConfig, ReplayConfig, RunConfig
    from looking.env.gym import LookAtEnv
    from looking.evaluation.baselines import BLIND_POSE, ORACLE_POSES
    from looking.evaluation.predictor_only import train_predictor_only
    from looking.evaluation.rollouts import evaluate_policy

    torch.set_num_threads(2)
    end_l = {}
    for name, pose in (("oracle", ORACLE_POSES[0]), ("random", None), ("blind", BLIND_POSE)):
        # ORACLE_POSES[0] is the side view at 0.3 m, along the wrist's flexion axis
        env_cfg = EnvConfig(camera=CameraConfig(kind="conventional"), camera_pose=pose, target_sensors=("wrist_flexion",))
        cfg = RunConfig(
            env=env_cfg,
            predictor=PredictorConfig(learning_rate=3e-4, torso_channels=(8, 16, 16), mlp=(128,)),
            agent=AgentConfig(n_step=1, torso_channels=(4,), policy_mlp=(8,), critic_mlp=(8,)),
            replay=ReplayConfig(capacity=10_000, batch_size=32, min_size=100),
        )
        learner = train_predictor_only(cfg, episodes=100, updates=800, seed=0)
        env = LookAtEnv(env_cfg)
        actor = Actor(learner.agent, 1, 0.0, np.random.default_rng(1), policy="zero")
        end_l[name] = evaluate_policy(learner, env, actor, episodes_per_target=12, seed=123)["summary"]["wrist_flexion"]["end_L"]
        env.close()
    # measured on the development machine: oracle 1.18, random 1.34, blind 1.36 (the prior).
    # Random against Blind is not asserted: at this scale a predictor learns nothing general
    # from 100 random views (more updates make it worse: it memorizes each episode's view).
    assert end_l["oracle"] < end_l["random"] - 0.05 and end_l["oracle"] < end_l["blind"] - 0.05, end_l
