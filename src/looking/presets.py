"""Named starting points for ``looking train --preset``: each is its values and one sentence
that says what it is for and where its result is. Flags given after ``--preset`` override
fields; the README's preset table gives their time on 2 cores."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from looking.config import (
    AgentConfig,
    CameraConfig,
    CurriculumConfig,
    EnvConfig,
    PredictorConfig,
    ReplayConfig,
    RunConfig,
)
from looking.errors import ConfigError


def smoke() -> RunConfig:
    """A minute on a CPU: every part of a run, tiny networks, nothing learned (the quickstart)."""
    return RunConfig(
        env=EnvConfig(camera=CameraConfig(kind="foveal"), episode_seconds=4.0),
        predictor=PredictorConfig(torso_channels=(8, 16, 16), mlp=(64, 64)),
        agent=AgentConfig(torso_channels=(8, 16, 16), policy_mlp=(64, 64), critic_mlp=(64, 64)),
        replay=ReplayConfig(capacity=2_000, batch_size=16, samples_per_insert=4.0, min_size=100),
        total_env_steps=400,
        checkpoint_every_s=20.0,
        log_every_updates=10,
        preset="smoke",
    )


def cpu_small() -> RunConfig:
    """The paper's networks at batch 32 and 60,000 steps (45 minutes on 2 cores): a size step
    towards ``paper``; its one run, before L became the TD cross-entropy, showed no learning."""
    return RunConfig(
        env=EnvConfig(camera=CameraConfig(kind="foveal")),
        agent=AgentConfig(policy_lr=1e-4),
        replay=ReplayConfig(capacity=100_000, batch_size=32, samples_per_insert=8.0, min_size=2_000),
        total_env_steps=60_000,
        checkpoint_every_s=300.0,
        preset="cpu-small",
    )


def cpu_demo() -> RunConfig:
    """Learning to look in about 12 minutes on 2 cores: a conventional camera, the two wrist
    targets, a frontal reset (docs/results-cpu-demo.md)."""
    quarter = math.pi / 4
    return RunConfig(
        env=EnvConfig(
            camera=CameraConfig(kind="conventional"),
            target_sensors=("wrist_flexion", "wrist_deviation"),
            reset_azimuth=(-quarter, quarter),
            reset_elevation=(0.3, 1.4),
            reset_distance=(0.3, 0.6),
            reset_yaw=(-math.pi / 8, math.pi / 8),
            physics_timestep=0.004,
        ),
        predictor=PredictorConfig(torso_channels=(8, 16, 16), mlp=(128,), learning_rate=1e-3, augment_shift=2),
        agent=AgentConfig(
            torso_channels=(8, 16, 16),
            policy_mlp=(64, 64),
            critic_mlp=(128, 128),
            policy_lr=3e-4,
            critic_lr=3e-4,
            n_step=3,
            eval_ema_rate=4e-4,
            reward_contrast=(1.0, 2.0),
        ),
        replay=ReplayConfig(capacity=20_000, batch_size=32, samples_per_insert=8.0, min_size=2_000),
        total_env_steps=70_000,
        milestone_every_steps=10_000,
        checkpoint_every_s=300.0,
        log_every_updates=100,
        preset="cpu-demo",
    )


def cpu_paper() -> RunConfig:
    """The paper's world (whole-sphere reset, foveal camera, five targets) at ``cpu-demo``'s
    network sizes, with a reset curriculum and target relabelling: 1 to 2.5 hours on 2 cores
    (docs/results-cpu-paper.md)."""
    base = cpu_demo()
    return dataclasses.replace(
        base,
        env=EnvConfig(camera=CameraConfig(kind="foveal")),
        agent=dataclasses.replace(base.agent, augment_shift=2, relabel_targets=True, reward_contrast=()),
        replay=dataclasses.replace(base.replay, capacity=100_000),
        curriculum=CurriculumConfig(widen_from_updates=2_500, widen_until_updates=20_000),
        total_env_steps=240_000,
        # Blind's and the Oracle's fits, a fifth of the run's 59,500 updates: on one collection
        # (seed 14, two poses, both wrists) 12,000 updates were no worse than 59,500
        # (docs/notebook/table1-2026-12-24.md, "does a still row need the preset's 59,500 updates?")
        still_row_updates=12_000,
        milestone_every_steps=20_000,
        preset="cpu-paper",
    )


def cpu_gripper() -> RunConfig:
    """``cpu-demo`` with Fetch's parallel gripper as the subject: the jaw's opening and the wrist's
    roll as targets, a reset from the gripper's side, where the jaw opens across the image (a
    still-view probe read the opening 3 times better from there than from the front), 120,000
    steps; it learns on one seed in three (docs/results-subjects.md)."""
    base = cpu_demo()
    quarter = math.pi / 4
    return dataclasses.replace(
        base,
        env=dataclasses.replace(
            base.env,
            subject="fetch_gripper",
            target_sensors=("gripper_opening", "wrist_roll"),
            reset_azimuth=(math.pi / 2 - quarter, math.pi / 2 + quarter),
        ),
        # One seed of three passes at 70,000 steps and at 120,000: the predictor leaves the prior
        # after 70,000 steps on some seeds, after 120,000 on others (docs/results-subjects.md).
        total_env_steps=120_000,
        preset="cpu-gripper",
    )


def cpu_humanoid() -> RunConfig:
    """``cpu-demo`` with gymnasium's humanoid as the subject: the right shoulder and the abdomen as
    targets (the joints a still view reads best: the elbow and the knee hardly read from 1.2 m),
    a frontal reset at a whole body's distance; no seed run with these targets yet
    (docs/results-subjects.md)."""
    base = cpu_demo()
    return dataclasses.replace(
        base,
        env=dataclasses.replace(base.env, subject="humanoid", target_sensors=("right_shoulder", "abdomen"), reset_distance=(0.8, 1.6)),
        preset="cpu-humanoid",
    )


def paper() -> RunConfig:
    """The paper's settings (section 4.1): 200M steps, a 1M replay, batch 256; for a GPU box."""
    return RunConfig(
        env=EnvConfig(camera=CameraConfig(kind="foveal")),
        replay=ReplayConfig(capacity=1_000_000, batch_size=256, samples_per_insert=8.0, min_size=10_000),
        total_env_steps=200_000_000,
        checkpoint_replay=False,
        preset="paper",
    )


#: The presets by name, in the order the README lists them.
PRESETS: dict[str, RunConfig] = {
    "smoke": smoke(),
    "cpu-small": cpu_small(),
    "cpu-demo": cpu_demo(),
    "cpu-paper": cpu_paper(),
    "cpu-gripper": cpu_gripper(),
    "cpu-humanoid": cpu_humanoid(),
    "paper": paper(),
}


def preset_config(name: str, **changes: Any) -> RunConfig:
    """The preset ``name`` with ``changes`` (field=value) applied; a clear error for an unknown name."""
    if name not in PRESETS:
        raise ConfigError(f"preset={name!r} is unknown; allowed {', '.join(PRESETS)}")
    return dataclasses.replace(PRESETS[name], **changes) if changes else PRESETS[name]
