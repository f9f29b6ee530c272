"""``looking bench rows``: Table 1's still-camera rows per hour, each row alone against all from one hand.

Times, side by side in one process, the two parts of a predictor-only row at a preset's
settings: collecting an episode (alone: the row's own world, physics and render; grouped:
one world for all rows, each rendering its view, :mod:`looking.evaluation.still_rows`) and a
predictor update (the same code either way; the rows' fits are not shared). Rows per hour
follow for the rows of one seed (Blind and the Oracle's poses), old against new: each row
alone with the training run's budget (its experience and its updates, as before 2026-12-23)
against all from one hand with the preset's still-row budget (the run's experience and
``RunConfig.still_row_updates``), and the part that one hand alone gives.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np
import torch

from looking.evaluation.baselines import BLIND_POSE, ORACLE_POSES, predictor_episodes, predictor_updates
from looking.presets import preset_config


def run(preset: str = "cpu-paper", episodes: int = 3, updates: int = 30, seed: int = 0, threads: int = 1) -> dict[str, Any]:
    """Time ``episodes`` episodes per way of collecting and ``updates`` predictor updates."""
    from looking.env.gym import LookAtEnv
    from looking.evaluation.still_rows import StillRow, one_hand
    from looking.learner import Learner
    from looking.replay import Episode, Replay
    from looking.training.actor import Actor, run_episode

    if threads:
        torch.set_num_threads(threads)
    cfg = dataclasses.replace(preset_config(preset), seed=seed)
    rows = [StillRow("blind", BLIND_POSE)] + [StillRow(f"pose-{k}", p) for k, p in enumerate(ORACLE_POSES)]
    learner = Learner(cfg, np.array([[-1.0, 1.0]] * len(cfg.env.target_sensors)))

    # Alone: each row's own world plays its episodes (as a predictor job does).
    t0 = time.perf_counter()
    for row in rows:
        env = LookAtEnv(row.config(cfg).env)
        env.reset(seed=seed)
        actor = Actor(learner.agent, len(cfg.env.target_sensors), 0.0, np.random.default_rng(seed), policy="zero")
        for _ in range(episodes):
            run_episode(env, actor, explore=False)
        env.close()
    alone_s = (time.perf_counter() - t0) / episodes  # all rows, per episode

    # Grouped: one world, every row's view rendered from it.
    env, views = one_hand(cfg, rows)
    env.reset(seed=seed)
    t0 = time.perf_counter()
    for _ in range(episodes):
        views.play_episode(env)
    grouped_s = (time.perf_counter() - t0) / episodes
    shape = env.observation_space["image"].shape
    env.close()

    # A predictor update, on a replay of random frames (its cost does not depend on them).
    replay = Replay(2_000, shape, len(cfg.env.target_sensors), cfg.agent.n_step, seed=seed)
    rng = np.random.default_rng(seed)
    T = cfg.env.steps_per_episode
    for _ in range(4):
        replay.add_episode(
            Episode(rng.integers(0, 256, (T + 1, *shape), dtype=np.uint8), rng.uniform(-1, 1, (T + 1, len(cfg.env.target_sensors))).astype(np.float32), np.zeros((T, 4), np.float32), 0)
        )
    learner.predictor_step(replay.sample(cfg.replay.batch_size))
    t0 = time.perf_counter()
    for _ in range(updates):
        learner.predictor_step(replay.sample(cfg.replay.batch_size))
    update_s = (time.perf_counter() - t0) / updates

    n = len(rows)
    # Old: each row alone with the run's own budget (as before 2026-12-23); new: from one hand
    # with the preset's still-row budget (``still_row_updates``).
    run_budget = dataclasses.replace(cfg, still_row_updates=0)
    budgets = {"run": (predictor_episodes(run_budget), predictor_updates(run_budget)), "preset": (predictor_episodes(cfg), predictor_updates(cfg))}

    fit_h = {k: n * updates_per_row * update_s / 3600 for k, (_, updates_per_row) in budgets.items()}  # every row's fit, one after another

    def hours(collect_s: float, budget: str) -> float:
        return budgets[budget][0] * collect_s / 3600 + fit_h[budget]

    h = {
        "alone_run_budget": hours(alone_s, "run"),
        "grouped_run_budget": hours(grouped_s, "run"),
        "grouped_preset_budget": hours(grouped_s, "preset"),
    }
    return {
        "preset": preset,
        "rows": n,
        "threads": threads,
        "collect_s_per_episode_all_rows": {"alone": round(alone_s, 3), "grouped": round(grouped_s, 3), "ratio": round(alone_s / grouped_s, 2)},
        "update_s": round(update_s, 4),
        "budget_per_row": {k: {"episodes": e, "updates": u} for k, (e, u) in budgets.items()},
        "hours_for_the_rows_of_one_seed": {k: round(v, 2) for k, v in h.items()},
        "rows_per_hour": {
            "old": round(n / h["alone_run_budget"], 2),
            "new": round(n / h["grouped_preset_budget"], 2),
            "ratio": round(h["alone_run_budget"] / h["grouped_preset_budget"], 2),
            "one_hand_alone": round(h["alone_run_budget"] / h["grouped_run_budget"], 2),
        },
        "fit_share_new": round(fit_h["preset"] / h["grouped_preset_budget"], 2),
    }
