"""The training episodes' improvement of L (with exploration noise) per target, mean per
10,000 env steps, with the updates and wall seconds at the end of each bucket, from a run's
metrics.jsonl: the "training curves" of docs/results-cpu-demo.md.

    python scripts/curve_table.py RUN_DIR [RUN_DIR ...]
"""

from __future__ import annotations

import sys
from pathlib import Path

from looking.analysis.curves import episode_series
from looking.training.logger import read_metrics


def table(run: Path, bucket: int = 10_000) -> list[str]:
    records = read_metrics(run)
    series = episode_series(records, "improvement")  # target -> (env_steps, values)
    # updates and wall seconds of the last episode in each bucket
    ends = {r["env_steps"] // bucket: (r["updates"], r["wall_s"]) for r in records if r.get("kind") == "episode"}
    lines = [f"{run}: " + "  ".join(series)]
    for k, (updates, wall) in sorted(ends.items()):
        cells = []
        for steps, values in series.values():
            inside = values[steps // bucket == k]
            cells.append(f"{inside.mean():+.2f}" if inside.size else "   - ")
        lines.append(f"  {k * bucket // 1000:4d}k  updates {updates:6d}  wall {wall:6.0f} s  " + "  ".join(cells))
    return lines


if __name__ == "__main__":
    for arg in sys.argv[1:]:
        print("\n".join(table(Path(arg))))
