"""The paper's analysis figures 4 to 9, drawn from arrays and records (no training code).

Each function writes one PNG atomically and returns its path. Image coordinates are the
normalized ones of :meth:`CameraGeometry.project` (u right, v down, [-1, 1] across the
widest scale).
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from looking.env.frames import upsample  # noqa: E402
from looking.errors import make_parent  # noqa: E402


def _save(fig: Any, path: str | Path) -> Path:
    out = Path(path)
    make_parent(out)
    tmp = out.with_name(out.name + ".tmp.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    tmp.replace(out)
    return out


def binned_band(series: list[tuple[np.ndarray, np.ndarray]], bins: int, x_max: float | None = None) -> tuple[np.ndarray, ...]:
    """Mean and 1.96 sigma over runs of per-run binned means.

    Args:
        series: one (x, y) per run (seed).
        bins: equal-width bins over [0, x_max].

    Returns:
        centres, mean, half width (NaN where fewer than two runs have data), runs per bin.
    """
    x_max = x_max or max((float(x.max()) for x, _ in series if len(x)), default=1.0)
    edges = np.linspace(0.0, x_max, bins + 1)
    per_run = np.full((len(series), bins), np.nan)
    for i, (x, y) in enumerate(series):
        if len(x) == 0:
            continue
        idx = np.clip(np.digitize(x, edges) - 1, 0, bins - 1)
        for b in range(bins):
            sel = idx == b
            if sel.any():
                per_run[i, b] = float(np.mean(y[sel]))
    counts = np.sum(~np.isnan(per_run), axis=0)
    with np.errstate(all="ignore"), warnings.catch_warnings():  # empty bins are NaN by design
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(per_run, axis=0)
        half = np.where(counts >= 2, 1.96 * np.nanstd(per_run, axis=0, ddof=1), np.nan)
    return (edges[:-1] + edges[1:]) / 2, mean, half, counts


def curves_figure(
    groups: dict[str, dict[str, list[tuple[np.ndarray, np.ndarray]]]],
    sensors: tuple[str, ...],
    path: str | Path,
    ylabel: str,
    xlabel: str,
    title: str,
    bins: int = 20,
    zero_line: bool = False,
    levels: dict[str, dict[str, float]] | None = None,
) -> Path:
    """One panel per sensor; a mean curve with a +-1.96 sigma band per group (figures 4, 5).

    ``groups[label][sensor]`` is a list of (x, y) series, one per seed; ``levels[label][sensor]``
    draws a dashed reference line (a baseline's evaluated level, say).
    """
    fig, axes = plt.subplots(1, len(sensors), figsize=(3.6 * len(sensors), 3.4), squeeze=False)
    for ax, sensor in zip(axes[0], sensors):
        for label, per_sensor in groups.items():
            series = per_sensor.get(sensor, [])
            if not series:
                continue
            x, m, h, n = binned_band(series, bins)
            line = ax.plot(x, m, lw=2, label=f"{label} ({len(series)} seed{'s' if len(series) != 1 else ''})")[0]
            ok = ~np.isnan(h)
            ax.fill_between(x[ok], (m - h)[ok], (m + h)[ok], color=line.get_color(), alpha=0.25)
        if zero_line:
            ax.axhline(0.0, color="k", lw=0.5)
        for k, (label, per_sensor_level) in enumerate((levels or {}).items()):
            if sensor in per_sensor_level:
                ax.axhline(per_sensor_level[sensor], color=f"C{k + 3}", ls="--", lw=1.2, label=label)
        ax.set(title=sensor, xlabel=xlabel)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    axes[0, 0].set_ylabel(ylabel)
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def uv_histograms(groups: dict[str, dict[str, np.ndarray]], sensors: tuple[str, ...], path: str | Path, title: str, bins: int = 24) -> Path:
    """Histograms of the target's image location at episode end (figures 6b, 6c, 7).

    ``groups[row_label][sensor]`` is an (E, 2) array of (u, v). The red box spans the 2.5 to
    97.5 percentiles along each axis; locations outside the image are clipped to its edge.
    """
    rows = list(groups)
    fig, axes = plt.subplots(len(rows), len(sensors), figsize=(2.8 * len(sensors), 2.8 * len(rows) + 0.6), squeeze=False)
    for i, row in enumerate(rows):
        for j, sensor in enumerate(sensors):
            ax = axes[i, j]
            uv = np.asarray(groups[row].get(sensor, np.zeros((0, 2))), dtype=float).reshape(-1, 2)
            if len(uv):
                uv = np.clip(uv, -1.0, 1.0)
                ax.hist2d(uv[:, 0], uv[:, 1], bins=bins, range=[[-1, 1], [-1, 1]], cmap="viridis")
                (u0, u1), (v0, v1) = np.percentile(uv[:, 0], [2.5, 97.5]), np.percentile(uv[:, 1], [2.5, 97.5])
                ax.add_patch(plt.Rectangle((u0, v0), u1 - u0, v1 - v0, fill=False, edgecolor="red", lw=1.5))
            ax.set_xlim(-1, 1)
            ax.set_ylim(1, -1)  # v points down, as in the image
            ax.set_aspect("equal")
            ax.set_xticks([-1, 0, 1])
            ax.set_yticks([-1, 0, 1])
            if i == 0:
                ax.set_title(sensor, fontsize=9)
            if j == 0:
                ax.set_ylabel(f"{row}\n(n={len(uv)})", fontsize=9)
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def first_last_frames(panels: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]], path: str | Path, title: str) -> Path:
    """Figure 6a: per target, the first (top) and last (bottom) frame with the target circled.

    ``panels[sensor] = (first_image, last_image, uv_first, uv_last)``, images (R, R, 3).
    """
    names = list(panels)
    fig, axes = plt.subplots(2, len(names), figsize=(2.8 * len(names), 6.0), squeeze=False)
    size = 210
    for j, name in enumerate(names):
        for i in range(2):
            image, uv = panels[name][i], np.asarray(panels[name][2 + i], dtype=float)
            ax = axes[i, j]
            ax.imshow(upsample(image, size), interpolation="nearest")
            x, y = (uv[0] + 1) / 2 * size, (uv[1] + 1) / 2 * size
            if -0.2 * size <= x <= 1.2 * size and -0.2 * size <= y <= 1.2 * size:
                ax.add_patch(plt.Circle((x, y), size * 0.06, fill=False, edgecolor="yellow", lw=2))
            ax.set_xlim(0, size)
            ax.set_ylim(size, 0)
            ax.axis("off")
            if i == 0:
                ax.set_title(name, fontsize=9)
    axes[0, 0].text(-10, size / 2, "first", rotation=90, va="center", ha="right")
    axes[1, 0].text(-10, size / 2, "last", rotation=90, va="center", ha="right")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def camera_positions(positions: dict[str, np.ndarray], center: np.ndarray, path: str | Path, title: str) -> Path:
    """Figure 8: camera end positions in 3D per target (purple) with their projections on
    the x-y (blue, the floor), x-z (green) and y-z (red) planes through the panel's corner."""
    names = list(positions)
    fig = plt.figure(figsize=(3.6 * len(names), 3.8))
    for j, name in enumerate(names):
        ax = fig.add_subplot(1, len(names), j + 1, projection="3d")
        p = np.asarray(positions[name], dtype=float).reshape(-1, 3) - np.asarray(center, dtype=float)
        lim = max(0.3, float(np.abs(p).max()) * 1.1) if len(p) else 1.0
        if len(p):
            ax.scatter(p[:, 0], p[:, 1], p[:, 2], color="purple", s=10, depthshade=False)
            ax.scatter(p[:, 0], p[:, 1], np.full(len(p), -lim), color="tab:blue", s=4, alpha=0.5)
            ax.scatter(p[:, 0], np.full(len(p), lim), p[:, 2], color="tab:green", s=4, alpha=0.5)
            ax.scatter(np.full(len(p), -lim), p[:, 1], p[:, 2], color="tab:red", s=4, alpha=0.5)
        ax.scatter([0], [0], [0], color="k", marker="x", s=30)
        ax.set(xlim=(-lim, lim), ylim=(-lim, lim), zlim=(-lim, lim), title=f"{name} (n={len(p)})")
        ax.tick_params(labelsize=6)
    fig.suptitle(title + " (x: hand centre; metres from it)")
    fig.tight_layout()
    return _save(fig, path)


def occluder_trajectories(
    runs: list[dict[str, Any]],
    center: np.ndarray,
    path: str | Path,
    title: str,
) -> Path:
    """Figure 9: camera trajectories from the same initial conditions, with and without the
    occluder, seen from above and from the side. Each run: ``{"label", "trajectory" (T, 3),
    "occluder": (4, 3) corners or None}``."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    c = np.asarray(center, dtype=float)
    for ax, (i, j), plane in ((axes[0], (0, 1), "from above (x, y)"), (axes[1], (0, 2), "from the side (x, z)")):
        ax.scatter([c[i]], [c[j]], color="k", marker="x", s=60, label="hand centre")
        for run in runs:
            t = np.asarray(run["trajectory"], dtype=float)
            line = ax.plot(t[:, i], t[:, j], lw=2, label=run["label"])[0]
            ax.scatter(t[:1, i], t[:1, j], color=line.get_color(), marker="o", s=30)
            ax.scatter(t[-1:, i], t[-1:, j], color=line.get_color(), marker="s", s=30)
            if run.get("occluder") is not None:
                q = np.asarray(run["occluder"], dtype=float)
                ax.fill(q[:, i], q[:, j], color="gray", alpha=0.4, label="occluder")
        ax.set(title=plane, aspect="equal")
        ax.legend(fontsize=8)
    fig.suptitle(title + " (o start, ■ end)")
    fig.tight_layout()
    return _save(fig, path)
