"""The training episodes' improvement of L (with exploration noise) per target, mean per
10,000 env steps, with the updates and wall seconds at the end of each bucket, from a run's
metrics.jsonl: the "training curves" of docs/results-cpu-demo.md.

    python scripts/curve_table.py RUN_DIR [RUN_DIR ...]
"""

from __future__ import annotations

import collections
import json
import sys
from pathlib import Path


def table(run: Path, bucket: int = 10_000) -> list[str]:
    values: dict[tuple[int, str], list[float]] = collections.defaultdict(list)
    updates: dict[int, int] = {}
    wall: dict[int, float] = {}
    targets: list[str] = []
    for line in (run / "metrics.jsonl").read_text().splitlines():
        row = json.loads(line)
        if row.get("kind") != "episode":
            continue
        k = row["env_steps"] // bucket
        target = row["target"]
        if target not in targets:
            targets.append(target)
        values[(k, target)].append(row[f"improvement/{target}"])
        updates[k], wall[k] = row["updates"], row["wall_s"]
    lines = [f"{run}: " + "  ".join(targets)]
    for k in sorted(updates):
        cells = "  ".join(f"{sum(v) / len(v):+.2f}" if (v := values[(k, t)]) else "   - " for t in targets)
        lines.append(f"  {k * bucket // 1000:4d}k  updates {updates[k]:6d}  wall {wall[k]:6.0f} s  {cells}")
    return lines


if __name__ == "__main__":
    for arg in sys.argv[1:]:
        print("\n".join(table(Path(arg))))
