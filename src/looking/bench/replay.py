"""``looking bench replay``: stored bytes per transition and the time to sample a batch."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from looking.replay import Episode, Replay


def run(
    capacity: int = 200_000, batch_size: int = 256, n_step: int = 3, episode_steps: int = 60, samples: int = 50, seed: int = 0
) -> dict[str, Any]:
    """Fill a foveal-sized replay to capacity, then time ``samples`` batch samples."""
    shape = (5, 21, 21, 3)
    replay = Replay(capacity, shape, 5, n_step, seed=seed)
    rng = np.random.default_rng(seed)
    frames = rng.integers(0, 256, (episode_steps + 1, *shape), dtype=np.uint8)
    t0 = time.perf_counter()
    episodes = capacity // (episode_steps + 1) + 1
    for i in range(episodes):
        replay.add_episode(
            Episode(
                frames=frames,
                sensors=np.zeros((episode_steps + 1, 5), np.float32),
                actions=np.zeros((episode_steps, 4), np.float32),
                target=i % 5,
            )
        )
    insert_s = time.perf_counter() - t0
    replay.sample(batch_size)
    t0 = time.perf_counter()
    for _ in range(samples):
        replay.sample(batch_size)
    sample_s = (time.perf_counter() - t0) / samples
    frame_bytes = int(np.prod(shape))
    bpt = replay.bytes_per_transition(episode_steps)
    return {
        "capacity": capacity,
        "bytes_per_transition": bpt,
        "frame_bytes": frame_bytes,
        "bytes_per_transition_over_frame": bpt / frame_bytes,
        "target_over_frame": 1.1,
        "gb_for_1M_transitions": bpt * 1e6 / 1e9,
        "sample_ms": sample_s * 1e3,
        "batch_size": batch_size,
        "insert_transitions_per_s": episodes * episode_steps / insert_s,
    }
