"""Training curves of one run, drawn from its metrics.jsonl (no training code imported)."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from looking.training.logger import read_metrics  # noqa: E402


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average (shorter at the start)."""
    if len(values) == 0 or window <= 1:
        return values
    c = np.cumsum(np.insert(values, 0, 0.0))
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(0, idx - window)
    return (c[idx] - c[lo]) / (idx - lo)


def episode_series(records: list[dict], metric: str, targets: tuple[str, ...] = ()) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per target sensor: (env_steps, values) of an episode metric such as ``improvement``.

    The keys come in the order of ``targets`` (pass the run's ``env.target_sensors``), then any
    other target in the order of its first episode. Without ``targets`` the order is the first
    episodes', which differs between seeds: a table that reads "flexion / deviation" from the
    first two keys must pass ``targets``."""
    out: dict[str, tuple[list, list]] = defaultdict(lambda: ([], []))
    for r in records:
        if r.get("kind") != "episode":
            continue
        key = f"{metric}/{r['target']}"
        if r.get(key) is not None:
            out[r["target"]][0].append(r["env_steps"])
            out[r["target"]][1].append(r[key])
    order = [t for t in targets if t in out] + [t for t in out if t not in targets]
    return {k: (np.array(out[k][0]), np.array(out[k][1])) for k in order}


def plot_run(run_dir: Path, path: Path | None = None) -> Path:
    """Write ``curves.png``: predictor losses, agent losses, and per-target L curves."""
    run_dir = Path(run_dir)
    records = read_metrics(run_dir)
    updates = [r for r in records if r.get("kind") == "update"]
    fig, axes = plt.subplots(2, 3, figsize=(16, 8.5))
    ax = axes[0, 0]
    if updates:
        steps = np.array([r["env_steps"] for r in updates])
        for key in sorted(k for k in updates[-1] if k.startswith("predictor_L/")):
            ax.plot(steps, smooth(np.array([r.get(key, np.nan) for r in updates], float), 5), label=key.split("/", 1)[1])
        ax.legend(fontsize=7)
    ax.set(title="predictor L (TD cross-entropy) at x_t, per sensor", xlabel="env steps", ylabel="L (nats)")
    for ax, key, title in ((axes[0, 1], "critic_loss", "critic loss (cross-entropy)"), (axes[0, 2], "q_mean", "mean Q")):
        if updates:
            ax.plot(steps, smooth(np.array([r.get(key, np.nan) for r in updates], float), 5))
            if key == "critic_loss":
                ax2 = ax.twinx()
                ax2.plot(steps, smooth(np.array([r.get("policy_loss", np.nan) for r in updates], float), 5), color="tab:orange")
                ax2.set_ylabel("policy loss", color="tab:orange")
        ax.set(title=title, xlabel="env steps")
    for ax, metric, title in (
        (axes[1, 0], "improvement", "target L improvement over an episode (fig. 4a)"),
        (axes[1, 1], "mean_L", "target L, episode mean (fig. 4b)"),
        (axes[1, 2], "end_L", "target L at episode end (Table 1)"),
    ):
        series = episode_series(records, metric)
        for target, (x, y) in sorted(series.items()):
            ax.plot(x, smooth(y, 20), label=target)
        if metric == "improvement":
            ax.axhline(0.0, color="k", lw=0.5)
        ax.set(title=title, xlabel="env steps", ylabel="L (nats)")
        if series:
            ax.legend(fontsize=7)
    fig.suptitle(f"{run_dir.name}: {len(updates)} update records, {sum(r.get('kind') == 'episode' for r in records)} episodes")
    # fixed margins, not tight_layout: it draws the figure once more to measure it, a third of
    # this plot's cost, which every run (every tiny test run too) pays at its end
    fig.subplots_adjust(left=0.045, right=0.96, bottom=0.065, top=0.92, wspace=0.28, hspace=0.32)
    out = Path(path) if path else run_dir / "curves.png"
    tmp = out.with_name(out.name + ".tmp.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    tmp.replace(out)
    return out
