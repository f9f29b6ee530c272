"""Training curves from a run's metrics: series per target in the run's order, banded means."""

from __future__ import annotations

import numpy as np
import pytest

from looking.analysis.paper_figures import binned_band
from looking.training.curves import episode_series


def test_binned_band_means_per_run_then_across_runs():
    runs = [
        (np.array([0.5, 1.5, 2.5, 3.5]), np.array([1.0, 2.0, 3.0, 4.0])),
        (np.array([0.5, 1.5, 2.5, 3.5]), np.array([3.0, 4.0, 5.0, 6.0])),
    ]
    x, mean, half, counts = binned_band(runs, bins=2, x_max=4.0)
    assert x == pytest.approx([1.0, 3.0])
    assert mean == pytest.approx([2.5, 4.5])  # run 1 bins 1.5, 3.5; run 2 bins 3.5, 5.5
    assert half == pytest.approx([1.96 * np.std([1.5, 3.5], ddof=1)] * 2)
    assert list(counts) == [2, 2]


def test_episode_series_follows_the_given_target_order_not_the_first_episodes():
    """A run whose first episode served deviation must still list flexion first when told: the
    curve tables read "flexion / deviation" from the first two keys."""
    records = [
        {"kind": "update", "env_steps": 0},
        {"kind": "episode", "env_steps": 60, "target": "dev", "improvement/dev": 0.5},
        {"kind": "episode", "env_steps": 120, "target": "flex", "improvement/flex": 0.25},
        {"kind": "episode", "env_steps": 180, "target": "touch", "improvement/touch": 0.0},
        {"kind": "episode", "env_steps": 240, "target": "dev", "improvement/dev": 0.75},
    ]
    assert list(episode_series(records, "improvement")) == ["dev", "flex", "touch"]  # first episodes' order
    series = episode_series(records, "improvement", ("flex", "dev", "absent"))
    assert list(series) == ["flex", "dev", "touch"]  # the given order, unlisted ones after, absent ones left out
    np.testing.assert_array_equal(series["dev"][0], [60, 240])
    np.testing.assert_array_equal(series["dev"][1], [0.5, 0.75])
