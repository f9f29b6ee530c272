"""Rendered episodes of a trained run: for figure 6a (first and last frames), figure 9
(occluder trajectories) and episode videos (the agent's scales beside a third-person view)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from looking.env.frames import composite_frame
from looking.env.gym import LookAtEnv
from looking.errors import ConfigError, make_parent
from looking.evaluation.rollouts import acting_net, evaluation_policy, load_run
from looking.training.actor import Actor


@dataclass
class Recording:
    """One rendered episode."""

    frames: list[np.ndarray] = field(default_factory=list)  # (N, R, R, 3) per step
    uv: list[np.ndarray] = field(default_factory=list)  # (N, 2) target location per scale
    camera_pos: list[np.ndarray] = field(default_factory=list)
    overview: list[np.ndarray] = field(default_factory=list)
    occluder: np.ndarray | None = None  # (4, 3) corners, None when absent or hidden


def occluder_corners(env: LookAtEnv) -> np.ndarray | None:
    """World corners of the occluding board, or None when the scene has none."""
    t = env.task
    g = t.ids.occluder_geom
    if t.ids.occluder_mocap < 0 or g < 0:
        return None
    half = t.model.geom_size[g][:2]
    local = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float) * np.array([half[0], half[1], 0.0])
    return t.data.geom_xpos[g] + local @ t.data.geom_xmat[g].reshape(3, 3).T


def record_episode(
    env: LookAtEnv,
    actor: Actor,
    seed: int,
    target_index: int,
    overview_size: tuple[int, int] | None = None,
    hide_occluder: bool = False,
) -> Recording:
    """Play one noise-free episode from ``env.reset(seed=seed)``; ``hide_occluder``: the
    reset draws the board and moves it out of the scene (same initial conditions, no
    occlusion; the environment's ``"hide_occluder"`` reset option)."""
    obs, info = env.reset(seed=seed, options={"target_index": target_index, "hide_occluder": hide_occluder})
    rec = Recording()
    if env.task.ids.occluder_mocap >= 0 and not hide_occluder:
        rec.occluder = occluder_corners(env)
    actor.begin_episode(obs)

    def add(obs: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        rec.frames.append(obs["image"])
        rec.uv.append(np.asarray(info["target_uv"]))
        rec.camera_pos.append(np.asarray(info["camera_pos"]))
        if overview_size is not None:
            rec.overview.append(env.task.render_overview(*overview_size))

    add(obs, info)
    truncated = False
    with torch.no_grad():
        while not truncated:
            obs, _, _, truncated, info = env.step(actor.act(obs, explore=False))
            add(obs, info)
    return rec


def write_video(rec: Recording, path: str | Path, fps: int = 5) -> Path:
    """MP4 (or GIF, by the suffix) of a recording made with ``overview_size``: the
    third-person view above the agent's scales, at the agent's 5 steps a second."""
    import imageio.v2 as imageio

    if not rec.overview:
        raise ValueError("the recording has no third-person frames; record it with overview_size")
    out = Path(path)
    if out.suffix.lower() not in (".mp4", ".gif"):
        raise ConfigError(f"video path {out} must end in .mp4 or .gif")
    make_parent(out)
    frames = [composite_frame(o, f) for o, f in zip(rec.overview, rec.frames)]
    tmp = out.with_name(out.stem + ".tmp" + out.suffix)
    if out.suffix.lower() == ".mp4":
        # Even sizes for yuv420p; macro_block_size 1 keeps the exact size.
        frames = [f[: f.shape[0] // 2 * 2, : f.shape[1] // 2 * 2] for f in frames]
        imageio.mimwrite(tmp, frames, fps=fps, macro_block_size=1)
    else:
        imageio.mimwrite(tmp, frames, duration=1000 / fps, loop=0)
    tmp.replace(out)
    return out


def record_run_episodes(
    run_dir: str | Path, episodes: list[dict[str, Any]], overview: bool = False, policy: str | None = None
) -> list[Recording]:
    """:func:`record_episode` for each of ``episodes`` (dicts of ``seed``, ``target`` and
    optionally ``hide_occluder``) with a run's latest policy, loading the run once.
    ``policy``: ``agent`` or ``ema`` (None: the run's evaluation policy, :func:`evaluation_policy`)."""
    cfg, learner, _, _, env = load_run(run_dir)
    net, acting = acting_net(learner, policy or evaluation_policy(cfg))
    try:
        return [
            record_episode(
                env,
                Actor(net, len(cfg.env.target_sensors), 0.0, np.random.default_rng(e["seed"]), policy=acting),
                e["seed"],
                e["target"],
                overview_size=(480, 360) if overview else None,
                hide_occluder=e.get("hide_occluder", False),
            )
            for e in episodes
        ]
    finally:
        env.close()
