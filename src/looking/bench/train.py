"""``looking bench train``: a few minutes of real training, acting beside learning in a child
process and in a thread against acting and learning one after the other, side by side in one
invocation.

Each variant is a real in-process run of the preset (same seed, same environment, the
learner's real updates) in a temporary directory, started with a small ``min_size`` so
that nearly all of its steps are in the learning regime. Reported per variant from the
run's summary: wall time, the acting, learning and overlapped shares of it, agent steps/s
and updates/s over the wall time, and each variant's speed ratio to sequential.
"""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path
from typing import Any

import torch

from looking.config import preset_config, with_torso_blocks
from looking.env.scene import hand_model_timestep


def run(
    preset: str = "cpu-demo",
    steps: int = 6000,
    seed: int = 0,
    threads: int = 0,
    variants: tuple[str, ...] = ("process", "thread", "sequential"),
    precisions: tuple[str, ...] = ("fp32",),
    torso_blocks: tuple[int, ...] = (),
    extra_updates: tuple[int, ...] = (),
    physics_timesteps: tuple[float, ...] = (),
) -> dict[str, Any]:
    """Train ``steps`` env steps per variant; return their shares and rates.

    Args:
        preset: the preset to train (its networks, batch, ratio and environment).
        steps: env steps per variant (after min_size = 10 episodes).
        seed: seed of every variant (the same for all).
        threads: torch intra-op threads (0: torch's default).
        variants: values of ``RunConfig.acting`` (``sequential``, ``thread``, ``process``).
        precisions: values of ``RunConfig.precision``, each crossed with every variant; an
            fp32 run is reported under the variant's name, a bf16 one as ``NAME-bf16``.
        torso_blocks: residual blocks per torso group (``PredictorConfig.torso_blocks`` and
            ``AgentConfig.torso_blocks`` together), each crossed with the rest; a run with a
            count other than the preset's is reported as ``...-blocksB``. Empty: the preset's.
        extra_updates: values of ``PredictorConfig.extra_updates``, each crossed with the
            rest; a value other than the preset's is reported as ``...-extraK``. Empty: the
            preset's.
        physics_timesteps: values of ``EnvConfig.physics_timestep`` in seconds, each crossed
            with the rest; a value other than the preset's is reported as ``...-tsS`` (S in
            ms; the preset's own, None, is the hand model's 2 ms). Empty: the preset's.
    """
    from looking.training import train

    base = preset_config(preset)
    min_size = 10 * base.env.steps_per_episode
    results: dict[str, Any] = {"preset": preset, "steps": steps, "seed": seed, "threads": threads or torch.get_num_threads()}
    own_blocks, own_extra = base.predictor.torso_blocks, base.predictor.extra_updates
    own_ts = base.env.physics_timestep or hand_model_timestep()
    # (key in the results, acting, precision, torso blocks, extra predictor updates, physics
    # step); an fp32 run with the preset's torsos, updates and step keeps the variant's own name
    runs = [
        (
            name
            + ("" if precision == "fp32" else f"-{precision}")
            + ("" if blocks == own_blocks else f"-blocks{blocks}")
            + ("" if extra == own_extra else f"-extra{extra}")
            + ("" if ts == own_ts else f"-ts{1000 * ts:g}"),
            name,
            precision,
            blocks,
            extra,
            ts,
        )
        for ts in physics_timesteps or (own_ts,)
        for extra in extra_updates or (own_extra,)
        for blocks in torso_blocks or (own_blocks,)
        for precision in precisions
        for name in variants
    ]
    for key, name, precision, blocks, extra, ts in runs:
        shaped = with_torso_blocks(base, blocks)
        cfg = dataclasses.replace(
            shaped,
            env=shaped.env if ts == own_ts else shaped.env.replace(physics_timestep=ts),
            predictor=dataclasses.replace(shaped.predictor, extra_updates=extra),
            acting=name,
            precision=precision,
            seed=seed,
            threads=threads,
            total_env_steps=min_size + steps,
            replay=dataclasses.replace(base.replay, min_size=min_size),
            checkpoint_every_s=1e9,
            checkpoint_replay=False,
        )
        with tempfile.TemporaryDirectory(prefix=f"bench-train-{name}-") as tmp:
            summary = train(cfg, Path(tmp) / "run", progress=False)
        wall = summary["wall_s"]
        results[key] = {
            "wall_s": wall,
            "acting_share": summary["acting_share"],
            "learning_share": summary["learning_share"],
            "overlap_share": summary["overlap_share"],
            "agent_steps_per_s": summary["env_steps"] / wall,
            "updates_per_s": summary["updates"] / wall,
            "updates": summary["updates"],
        }
    for key, *_ in runs:
        if key != "sequential" and "sequential" in results:
            # Ratios to the fp32 sequential loop, the in-process default.
            results[f"speedup_{key}_over_sequential"] = results["sequential"]["wall_s"] / results[key]["wall_s"]
    return results
