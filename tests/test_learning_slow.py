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
def test_oracle_beats_random_beats_blind_on_wrist_flexion():
    """The Table 1 bounds from predictors trained alone, scored on the same held-out hand
    motions, paired episode by episode: the Oracle (a fixed camera looking at the hand) beats
    Random (random still views), which beats Blind (a camera looking away: only the prior),
    on wrist flexion. The views are cpu-demo's frontal reset: at this budget a predictor
    generalizes across those views, not across the whole sphere (docs/evaluation.md,
    "Random against Blind at CPU scale")."""
    from looking.config import AgentConfig, CameraConfig, EnvConfig, PredictorConfig, ReplayConfig, RunConfig
    from looking.evaluation.baselines import BLIND_POSE, ORACLE_POSES
    from looking.evaluation.predictor_only import compare_views
    from looking.presets import PRESETS

    demo = PRESETS["cpu-demo"].env
    cfg = RunConfig(
        env=EnvConfig(
            camera=CameraConfig(kind="conventional"),
            target_sensors=("wrist_flexion",),
            reset_azimuth=demo.reset_azimuth,
            reset_elevation=demo.reset_elevation,
            reset_distance=demo.reset_distance,
            reset_yaw=demo.reset_yaw,
        ),
        predictor=PredictorConfig(learning_rate=3e-4, torso_channels=(8, 16, 16), mlp=(128,)),
        agent=AgentConfig(n_step=1, torso_channels=(4,), policy_mlp=(8,), critic_mlp=(8,)),
        replay=ReplayConfig(capacity=10_000, batch_size=32, min_size=100),
    )
    # ORACLE_POSES[0] is the side view at 0.3 m, along the wrist's flexion axis
    poses = {"oracle": ORACLE_POSES[0], "random": None, "blind": BLIND_POSE}
    result = compare_views(cfg, poses, episodes=60, updates=600, eval_episodes=24)
    end_l, paired = result["summary"], result["paired"]
    assert result["hand_motion_paired"]  # the camera pose does not change the hand's motion
    # Measured on the development machine (L, nats; these 24 held-out episodes): end_L oracle
    # 2.62, random 3.46, blind 3.71 (the prior; its TD fixed point is 3.81); random - blind
    # -0.25 +- 0.08 (s.e.). On the default reset (whole sphere, yaw within pi/2) the same budget
    # gives random 3.81 against blind 3.71 (+0.10 +- 0.16): 60 random views are memorized.
    # (a paired mean is the difference of the two methods' mean end_L over the same episodes)
    assert paired["oracle-random"]["mean"] < -0.05 and paired["oracle-blind"]["mean"] < -0.05, (end_l, paired)
    assert paired["random-blind"]["mean"] < 0.0, (end_l, paired)
