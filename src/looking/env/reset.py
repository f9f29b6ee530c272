"""Where the camera bot starts an episode: its reset ranges, and the curriculum that widens them.

The reset pose is drawn uniformly from four (min, max) ranges (azimuth, elevation, distance,
yaw; ``EnvConfig.reset_*``), or fixed (``EnvConfig.camera_pose``: the Blind and Oracle
cameras). The rest of a reset (hand pose, box, lights, board) is the task's
(:meth:`looking.env.task.LookAtTask.reset`).

The reset curriculum (``RunConfig.curriculum``): training resets that widen from a narrow
start (by default ``cpu-demo``'s frontal one) to the environment's own ranges.

Why: on the paper's whole-sphere reset a small predictor trained on few views does not
generalize across them (docs/evaluation.md, "Random against Blind at CPU scale"), so the
agent's reward carries little contrast between views early on. Starting where the predictor
does generalize and widening as training goes on is the option the issue on the paper's
world allows; it is off unless configured, and a run is evaluated on the environment's
ranges. The widening is a function of the learner update that produced the acting policy
(the ``version`` every acting path carries), not of an acting process's own episode count,
so every way of acting widens alike.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from looking.config import CurriculumConfig, RunConfig, linear_ramp


def reset_pose(
    rng: np.random.Generator, ranges: Sequence[tuple[float, float]], camera_pose: Sequence[float] | None = None
) -> list[float]:
    """The camera bot's joints at a reset: uniform within each of the four ``ranges``, or
    ``camera_pose`` where it is fixed. The four draws are taken either way, so a fixed camera
    leaves the rest of the reset's random stream where a moving one would."""
    if len(ranges) != 4:
        raise ValueError(f"reset_ranges must give 4 (min, max) ranges, got {len(ranges)}")
    random_pose = [rng.uniform(a, b) for a, b in ranges]
    return random_pose if camera_pose is None else list(camera_pose)


def batched_reset_pose(
    uniform: Callable[[Sequence[float], Sequence[float], tuple[int, ...]], Any],
    ranges: Sequence[tuple[float, float]],
    camera_pose: Sequence[float] | None,
    worlds: int,
) -> Any:
    """:func:`reset_pose` for ``worlds`` worlds at once (the warp backend): ``uniform(lo, hi,
    shape)`` draws a [worlds, 4] tensor from the backend's generator, always, so a fixed
    camera leaves the rest of the reset's draws where a moving one would."""
    import torch

    lo, hi = [a for a, _ in ranges], [b for _, b in ranges]
    pose = uniform(lo, hi, (worlds, 4))  # drawn always, as the CPU task does
    if camera_pose is None:
        return pose
    return torch.as_tensor(camera_pose, dtype=pose.dtype, device=pose.device).expand(worlds, 4)


def widening(cfg: CurriculumConfig, version: int) -> float:
    """w in [0, 1] at learner update ``version``: 0 before ``widen_from_updates``, 1 from
    ``widen_until_updates`` (and always 1 without a curriculum)."""
    return linear_ramp(version, cfg.widen_from_updates, cfg.widen_until_updates) if cfg.enabled else 1.0


def reset_ranges(cfg: RunConfig, version: int) -> tuple[tuple[float, float], ...]:
    """The camera bot's reset ranges (azimuth, elevation, distance, yaw) of a training
    episode played by the policy of update ``version``: each bound moved linearly from the
    curriculum's start to the environment's range by :func:`widening`."""
    w = widening(cfg.curriculum, version)
    return tuple(
        (a0 + w * (a1 - a0), b0 + w * (b1 - b0))
        for (a0, b0), (a1, b1) in zip(cfg.curriculum.start_ranges, cfg.env.cambot_reset_ranges)
    )


def reset_options(cfg: RunConfig, version: int, options: dict[str, Any] | None = None) -> dict[str, Any] | None:
    """``options`` for ``env.reset`` of a training episode: with a curriculum, ``options``
    plus ``reset_ranges`` (:func:`reset_ranges`); without one, ``options`` unchanged."""
    if not cfg.curriculum.enabled:
        return options
    return {**(options or {}), "reset_ranges": reset_ranges(cfg, version)}
