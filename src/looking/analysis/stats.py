"""Statistical tests shared by the analyses (the demo's paired tests, time to effect, the
section-4 behaviours)."""

from __future__ import annotations

import math

import numpy as np


def paired_t(a: list[float] | np.ndarray, b: list[float] | np.ndarray) -> dict[str, float]:
    """Paired t-test of a against b (two-sided): mean and s.e. of a - b, t, p and n."""
    from scipy import stats

    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.shape != y.shape or x.ndim != 1 or len(x) < 2:
        raise ValueError(f"a paired test needs two equally long series of at least 2 values, got {x.shape} and {y.shape}")
    d = x - y
    se = float(d.std(ddof=1) / math.sqrt(len(d)))
    if se == 0.0:
        t, p = (math.inf if d.mean() > 0 else -math.inf if d.mean() < 0 else 0.0), (0.0 if d.mean() != 0 else 1.0)
    else:
        res = stats.ttest_rel(x, y)
        t, p = float(res.statistic), float(res.pvalue)
    return {"mean_diff": float(d.mean()), "se": se, "t": t, "p": p, "n": int(len(d))}


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value for ``b`` and ``c`` discordant pairs (a binomial
    test of b against n = b + c at one half); 1.0 when there are none."""
    from scipy import stats

    n = b + c
    if n == 0:
        return 1.0
    return float(stats.binomtest(b, n, 0.5).pvalue)


def energy_distance_test(x: np.ndarray, y: np.ndarray, permutations: int = 2000, seed: int = 0) -> dict[str, float]:
    """Energy distance between two samples of points (rows) and its permutation p-value
    (the fraction of label shufflings, with the observed one counted, whose distance is at
    least as large)."""
    x, y = np.atleast_2d(np.asarray(x, float)), np.atleast_2d(np.asarray(y, float))
    if len(x) < 2 or len(y) < 2 or x.shape[1] != y.shape[1]:
        raise ValueError(f"an energy-distance test needs two samples of at least 2 points of one dimension, got {x.shape} and {y.shape}")
    z = np.concatenate([x, y])
    d = np.linalg.norm(z[:, None, :] - z[None, :, :], axis=-1)
    n = len(x)

    def stat(idx: np.ndarray) -> float:
        a, b = idx[:n], idx[n:]
        return float(2 * d[np.ix_(a, b)].mean() - d[np.ix_(a, a)].mean() - d[np.ix_(b, b)].mean())

    observed = stat(np.arange(len(z)))
    rng = np.random.default_rng(seed)
    as_large = sum(stat(rng.permutation(len(z))) >= observed - 1e-12 for _ in range(permutations))
    return {"energy_distance": observed, "p": (as_large + 1) / (permutations + 1), "permutations": permutations}


def same_episodes(digest_a: np.ndarray, digest_b: np.ndarray) -> bool:
    """Whether two evaluations' hand digests (one per episode, in order) show the same
    episodes: equal counts and every digest equal. The hand's motion does not depend on the
    camera (tests/test_env.py), so the same episode gives the same digest whatever the
    policy; no tolerance is allowed. (Files evaluated before 2026-12-23 may fail this: the
    camera bot's limit constraints then perturbed the hand in MuJoCo's solver, and the
    Geometric camera's servo re-read the sensors a physics step late.)"""
    a, b = np.asarray(digest_a, dtype=float), np.asarray(digest_b, dtype=float)
    return a.shape == b.shape and bool(np.array_equal(a, b))
