"""The training episodes' improvement of L (with exploration noise) per target, mean per
10,000 env steps, with the updates and wall seconds at the end of each bucket, from a run's
metrics.jsonl: the "training curves" of docs/results-cpu-demo.md.

    python experiments/curve_table.py RUN_DIR [RUN_DIR ...]
    python experiments/curve_table.py --ignition RUN_DIR [RUN_DIR ...]
    python experiments/curve_table.py --ignition --targets wrist_flexion wrist_deviation RUN_DIR  # cpu-paper

``--ignition``: one line per run in the form of ``docs/results/ten-minutes/ignition/curves.txt``:
per 5,000-step bin the predictor's replay L (its training batches, mean of the logged updates)
of the run's first two targets in its config's order (cpu-demo: wrist flexion / wrist
deviation; ``--targets`` names two others, e.g. cpu-paper's wrists), then the training
episodes' mean improvement of the same two. (Before 2026-12-21 the
order was that of the run's first episodes, so lines of seeds whose first episode served wrist
deviation had the two swapped; docs/results-cpu-demo.md, "A correction".)
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from looking.training.checkpoint import load_run_config
from looking.training.curves import episode_series
from looking.training.logger import read_metrics


def _gain_cells(series: Iterable[tuple[np.ndarray, np.ndarray]], bucket: int, k: int, missing: str) -> list[str]:
    """Each series' mean improvement in bucket k (``missing`` where it has no episode there)."""
    cells = []
    for steps, values in series:
        inside = values[steps // bucket == k]
        cells.append(f"{inside.mean():+.2f}" if inside.size else missing)
    return cells


def _improvement_series(run: Path) -> tuple[list[dict], dict[str, tuple[np.ndarray, np.ndarray]]]:
    """The run's metrics records, and per target (in the run's ``env.target_sensors`` order, so
    that columns read the same on every seed) the training episodes' (env_steps, improvement)."""
    records = read_metrics(run)
    return records, episode_series(records, "improvement", load_run_config(run).env.target_sensors)


def table(run: Path, bucket: int = 10_000) -> list[str]:
    records, series = _improvement_series(run)
    # updates and wall seconds of the last episode in each bucket
    ends = {r["env_steps"] // bucket: (r["updates"], r["wall_s"]) for r in records if r.get("kind") == "episode"}
    lines = [f"{run}: " + "  ".join(series)]
    for k, (updates, wall) in sorted(ends.items()):
        cells = _gain_cells(series.values(), bucket, k, missing="   - ")
        lines.append(f"  {k * bucket // 1000:4d}k  updates {updates:6d}  wall {wall:6.0f} s  " + "  ".join(cells))
    return lines


def ignition_line(run: Path, bucket: int = 5_000, targets: list[str] | None = None) -> str:
    records, series = _improvement_series(run)
    names = targets or list(series)[:2]
    unknown = [n for n in names if n not in series]
    if unknown:
        raise SystemExit(f"{run}: no training episodes of {', '.join(unknown)}; its targets are {', '.join(series)}")
    updates: dict[int, list[dict]] = {}  # bucket -> its logged updates, grouped in one pass
    for r in records:
        if r.get("kind") == "update":
            updates.setdefault(r["env_steps"] // bucket, []).append(r)
    cells = []
    for k in sorted({r["env_steps"] // bucket for r in records}):
        rows = updates.get(k, [])
        replay = "/".join(f"{np.mean([r[f'predictor_L/{n}'] for r in rows]):.2f}" if rows else "-" for n in names)
        gains = _gain_cells((series[n] for n in names), bucket, k, missing="-")
        cells.append(f"{k * bucket // 1000}k {replay} {'/'.join(gains)}")
    return f"{run.name} " + " | ".join(cells)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path, metavar="RUN_DIR", help="training run directories (looking train --run-dir)")
    parser.add_argument("--ignition", action="store_true", help="one line per run: replay L and improvement per 5,000-step bin")
    parser.add_argument("--targets", nargs=2, metavar="TARGET", help="with --ignition: these two targets (default: the run's first two)")
    args = parser.parse_args()
    for run in args.runs:
        print(ignition_line(run, targets=args.targets) if args.ignition else "\n".join(table(run)))
