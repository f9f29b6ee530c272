"""Predictor-only jobs (the Blind and Oracle rows, fixed-camera studies): paired views, the run device, progress, exact resume."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from looking.presets import PRESETS


def test_compare_views_pairs_methods_on_the_same_hand_motion():
    """Every method is scored on the same held-out hand motions, the paired differences
    are those of the per-episode errors, and the strata split the random views' episodes."""
    from looking.config import AgentConfig, CameraConfig, EnvConfig, PredictorConfig, ReplayConfig, RunConfig
    from looking.evaluation.baselines import BLIND_POSE
    from looking.evaluation.still_rows import compare_views

    cfg = RunConfig(
        env=EnvConfig(camera=CameraConfig(kind="conventional"), target_sensors=("wrist_flexion",), episode_seconds=1.0),
        predictor=PredictorConfig(torso_channels=(4,), mlp=(16,)),
        agent=AgentConfig(n_step=1, torso_channels=(4,), policy_mlp=(8,), critic_mlp=(8,)),
        replay=ReplayConfig(capacity=1000, batch_size=8, min_size=10),
    )
    r = compare_views(cfg, {"random": None, "blind": BLIND_POSE}, episodes=3, updates=2, eval_episodes=8, close_m=2.5)
    assert r["hand_motion_paired"]
    random_l, blind_l = np.asarray(r["per_method"]["random"]["end_L"]), np.asarray(r["per_method"]["blind"]["end_L"])
    assert len(random_l) == len(blind_l) == 8
    assert r["paired"]["random-blind"]["mean"] == pytest.approx(float((random_l - blind_l).mean()))
    assert r["summary"]["random"]["end_L"] == pytest.approx(float(random_l.mean()))
    frac = r["strata"]["informative_fraction"]
    assert 0.0 <= frac <= 1.0
    parts = [
        (r["strata"][p]["random"], w)
        for p, w in (("informative", frac), ("uninformative", 1 - frac))
        if r["strata"][p]["random"] is not None
    ]
    assert sum(v * w for v, w in parts) == pytest.approx(float(random_l.mean()))  # the strata partition the episodes


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="needs a machine without CUDA")
def test_predictor_only_training_uses_the_run_device():
    """Blind and Oracle predictors train on ``RunConfig.device`` like the training runs; a
    device this machine lacks is a clear error before any episode is collected."""
    import dataclasses

    from looking.evaluation.predictor_only import train_predictor_only

    cfg = dataclasses.replace(PRESETS["smoke"], device="cuda")
    with pytest.raises(ValueError, match="CUDA is not available"):
        train_predictor_only(cfg, episodes=1, updates=1)


def test_predictor_only_training_shows_its_progress(capsys):
    """The Blind and Oracle fits run for most of an hour at a preset's budget: they show bars
    for the collection and the fit, labelled with the pose."""
    from looking.evaluation.predictor_only import train_predictor_only

    cfg = _fixed_smoke()
    calls = []  # after_update: a learning curve from one fit (scripts/probe_views.py alone)
    learner = train_predictor_only(
        cfg, episodes=2, updates=3, progress=True, desc="oracle pose 1/6", after_update=lambda done, lr: calls.append((done, lr.updates))
    )
    err = capsys.readouterr().err
    assert "oracle pose 1/6: collect" in err and "oracle pose 1/6: fit" in err
    assert learner.updates == 3
    assert calls == [(1, 1), (2, 2), (3, 3)]  # after each update, with the count done


def _fixed_smoke(seed: int = 0):
    cfg = dataclasses.replace(PRESETS["smoke"], seed=seed)
    return dataclasses.replace(cfg, env=cfg.env.replace(camera_pose=(0.0, 0.35, 0.3, 0.0)))


def _predictor_weights(learner):
    return {k: v.clone() for k, v in learner.predictor.state_dict().items()}


@pytest.mark.parametrize("stop_at", ["collect", "fit"])
def test_an_interrupted_predictor_job_continues_to_the_same_predictor(tmp_path, monkeypatch, stop_at):
    """Blind and each Oracle pose take most of an hour: Ctrl-C during the collection or the
    fit checkpoints the job, and the same call again continues it to the predictor that an
    uninterrupted job gives, bit for bit (episodes, sampler, shifts and Adam all restored)."""
    import os
    import signal

    import torch

    import looking.evaluation.predictor_only as po

    cfg = _fixed_smoke()
    cfg = dataclasses.replace(cfg, predictor=dataclasses.replace(cfg.predictor, augment_shift=1))  # shifts draw on torch's generator
    whole = _predictor_weights(po.train_predictor_only(cfg, episodes=3, updates=6, seed=4))

    real_episode = po.run_episode
    played = []

    def episode_then_ctrl_c(*args, **kwargs):
        out = real_episode(*args, **kwargs)
        played.append(1)
        if stop_at == "collect" and len(played) == 2:
            os.kill(os.getpid(), signal.SIGINT)  # as Ctrl-C: the handler asks the job to stop
        return out

    def ctrl_c_at_update_3(done, learner):
        if stop_at == "fit" and done == 3 and len(played) == 3:
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(po, "run_episode", episode_then_ctrl_c)
    state = tmp_path / "partial"
    with pytest.raises(KeyboardInterrupt, match="run the same command again"):
        po.train_predictor_only(cfg, episodes=3, updates=6, seed=4, state_dir=state, checkpoint_every_s=1e9, after_update=ctrl_c_at_update_3)
    assert (state / "job.json").is_file() and list((state / "checkpoints").glob("step_*"))
    torch.manual_seed(123)  # the global generator is restored from the checkpoint, not reused
    resumed = po.train_predictor_only(cfg, episodes=3, updates=6, seed=4, state_dir=state, checkpoint_every_s=1e9)
    assert len(played) == 3  # no episode played twice: the collection continued where it stopped
    assert resumed.updates == 6
    for name, value in _predictor_weights(resumed).items():
        assert torch.equal(value, whole[name]), name
    with pytest.raises(Exception, match="other settings"):  # the directory belongs to that job
        po.train_predictor_only(cfg, episodes=3, updates=7, seed=4, state_dir=state)


def test_a_predictor_job_started_before_a_new_config_field_still_continues(tmp_path):
    """A job directory written before a config field existed (its job.json lacks the field)
    is the same job when the field is at its default, and another job when it is not."""

    import looking.evaluation.predictor_only as po

    cfg = _fixed_smoke()
    config = po.config_to_dict(cfg)
    del config["agent"]["eval_ema_rate"]  # as a job from before that field
    state = tmp_path / "partial"
    state.mkdir()
    fingerprint = {"config": config, "episodes": 3, "updates": 6, "seed": 4, "camera_policy": "zero"}
    (state / "job.json").write_text(json.dumps(fingerprint))
    po.claim(state, {**fingerprint, "config": po.config_to_dict(cfg)})  # accepted
    changed = dataclasses.replace(cfg, agent=dataclasses.replace(cfg.agent, eval_ema_rate=1e-3))
    with pytest.raises(Exception, match="other settings"):
        po.claim(state, {**fingerprint, "config": po.config_to_dict(changed)})


@pytest.mark.slow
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
    from looking.evaluation.still_rows import compare_views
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
            physics_timestep=demo.physics_timestep,  # cpu-demo's 4 ms step: the collection is a third faster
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
    # Measured on the development machine (L, nats; these 24 held-out episodes; 2026-12-22 at the
    # 4 ms step): end_L oracle 2.66, random 3.47, blind 3.71 (the prior; its TD fixed point is
    # 3.81); random - blind -0.24 +- 0.08 (s.e.); at the 2 ms step 2.62, 3.46, 3.71, -0.25.
    # On the default reset (whole sphere, yaw within pi/2) the same budget
    # gives random 3.81 against blind 3.71 (+0.10 +- 0.16): 60 random views are memorized.
    # (a paired mean is the difference of the two methods' mean end_L over the same episodes)
    assert paired["oracle-random"]["mean"] < -0.05 and paired["oracle-blind"]["mean"] < -0.05, (end_l, paired)
    assert paired["random-blind"]["mean"] < 0.0, (end_l, paired)
