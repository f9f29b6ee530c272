"""``looking bench train``: a few minutes of real training of a preset, in variants side by side
in one invocation (the physics step, the learner's precision).

Each variant is a real in-process run of the preset (same seed, same environment, the
learner's real updates) in a temporary directory, started with a small ``min_size`` so
that nearly all of its steps are in the learning regime. Reported per variant from the
run's summary: wall time, its acting and learning shares, agent steps/s and updates/s over
the wall time, and each variant's speed ratio to the preset's own.
"""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path
from typing import Any

import torch

from looking.env.scene import model_timestep
from looking.presets import preset_config


def run(
    preset: str = "cpu-demo",
    steps: int = 6000,
    seed: int = 0,
    threads: int = 0,
    precisions: tuple[str, ...] = ("fp32",),
    physics_timesteps: tuple[float, ...] = (),
) -> dict[str, Any]:
    """Train ``steps`` env steps per variant; return their shares and rates.

    Args:
        preset: the preset to train (its networks, batch, ratio and environment).
        steps: env steps per variant (after min_size = 10 episodes).
        seed: seed of every variant (the same for all).
        threads: torch intra-op threads (0: torch's default).
        precisions: values of ``RunConfig.precision``; a bf16 run is reported as ``PRESET-bf16``.
        physics_timesteps: values of ``EnvConfig.physics_timestep`` in seconds, each crossed
            with every precision; one other than the preset's is reported as ``...-tsS`` (S in
            ms; the hand model's own step is 2 ms). Empty: the preset's. The preset's own run
            (its step, fp32) is reported under the preset's name.
    """
    from looking.training import train

    base = preset_config(preset)
    min_size = 10 * base.env.steps_per_episode
    results: dict[str, Any] = {"preset": preset, "steps": steps, "seed": seed, "threads": threads or torch.get_num_threads()}
    own_ts = base.env.physics_timestep or model_timestep(base.env)
    own = preset
    runs = [
        (own + ("" if precision == "fp32" else f"-{precision}") + ("" if ts == own_ts else f"-ts{1000 * ts:g}"), precision, ts)
        for ts in physics_timesteps or (own_ts,)
        for precision in precisions
    ]
    for key, precision, ts in runs:
        cfg = dataclasses.replace(
            base,
            env=base.env if ts == own_ts else base.env.replace(physics_timestep=ts),
            precision=precision,
            seed=seed,
            threads=threads,
            total_env_steps=min_size + steps,
            replay=dataclasses.replace(base.replay, min_size=min_size),
            checkpoint_every_s=1e9,
            checkpoint_replay=False,
        )
        with tempfile.TemporaryDirectory(prefix="bench-train-") as tmp:
            summary = train(cfg, Path(tmp) / "run", progress=False)
        wall = summary["wall_s"]
        results[key] = {
            "wall_s": wall,
            "acting_share": summary["acting_share"],
            "learning_share": summary["learning_share"],
            "agent_steps_per_s": summary["env_steps"] / wall,
            "updates_per_s": summary["updates"] / wall,
            "updates": summary["updates"],
        }
    if own in results:
        for key, *_ in runs:
            if key != own:
                results[f"speedup_{key}_over_{own}"] = results[own]["wall_s"] / results[key]["wall_s"]
    return results
