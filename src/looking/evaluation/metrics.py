"""The paper's per-episode measures of prediction error (figure 4 and Table 1).

Training logs them for every episode it plays, and evaluation for every noise-free episode,
so both import them from here.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from looking.learner import Learner, prediction_errors
from looking.nets.impala import frames_to_input
from looking.replay import Episode

#: Steps averaged at an episode's start and end for its improvement (paper figure 4a).
EDGE_STEPS = 3


#: Per-episode quantities of :func:`episode_metrics`, in the paper's L and in KL.
EPISODE_METRICS: tuple[str, ...] = ("mean_L", "start_L", "end_L", "improvement", "mean_KL", "start_KL", "end_KL", "improvement_KL")


def hand_digest(sensors: np.ndarray) -> float:
    """An episode's hand-motion digest: the sum of |readings| over it, to 3 decimals. The hand's
    motion does not depend on the camera, so two evaluations of the same episode have equal
    digests, which every paired test checks."""
    return round(float(np.abs(sensors).sum()), 3)


def episode_metrics(learner: Learner, episode: Episode) -> dict[str, float]:
    """The target sensor's prediction error along an episode (paper figure 4).

    L is the distributional TD loss value (a cross-entropy in nats, the paper's Table 1
    unit); KL is L minus the TD target's entropy. ``mean_L``: mean over the episode;
    ``start_L`` / ``end_L``: mean over its first / last EDGE_STEPS steps (``end_L`` is
    Table 1's quantity); ``improvement = start_L - end_L`` (figure 4a); the same four with
    ``_KL`` for the KL.
    """
    frames = torch.from_numpy(episode.frames)
    prev = torch.cat([frames[:1], frames[:-1]])  # f_{-1} = f_0
    x = frames_to_input(torch.stack([prev, frames], dim=1), channels_last=True).to(learner.device)
    sensors_next = torch.from_numpy(episode.sensors[1:]).to(learner.device)
    errors = prediction_errors(learner.predictor, x, sensors_next, learner.sup)
    out: dict[str, float] = {}
    for unit, values in (("L", errors.L), ("KL", errors.KL)):
        e = values[:, episode.target].cpu().numpy()
        start, end = float(e[:EDGE_STEPS].mean()), float(e[-EDGE_STEPS:].mean())
        suffix = "" if unit == "L" else "_KL"
        out.update({f"mean_{unit}": float(e.mean()), f"start_{unit}": start, f"end_{unit}": end, f"improvement{suffix}": start - end})
    return out


def own_motion(geometry: Any, camera_pos: np.ndarray, camera_xmat: np.ndarray, target_pos: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(T, 2) the target's own widest-scale image motion per step: its position at t+1
    projected through the camera of t, minus its image position at t. ``camera_pos`` (T+1, 3),
    ``camera_xmat`` (T+1, 9), ``target_pos`` (T+1, 3), ``uv`` (T+1, 2): one episode's steps."""
    out = np.empty((len(uv) - 1, 2))
    for t in range(len(uv) - 1):
        seen_from_t, _ = geometry.project(camera_pos[t], camera_xmat[t], target_pos[t + 1][None])
        out[t] = seen_from_t[0, 0] - uv[t]
    return out
