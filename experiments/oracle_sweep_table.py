"""A partial Oracle sweep as a table: end-of-episode L per measured pose and target, the best
pose so far per target (the Oracle's rule: lowest mean end L), and every other row of Table 1
minus that best pose (two-sided paired t on the same episodes). Prints markdown.

    python experiments/oracle_sweep_table.py docs/results/cpu-paper/table1-seed4

expects ROW/oracle-poses/K.json (``looking baseline oracle ... --poses K`` writes
OUT/poses/K.json) and ROW/{ours,geometric,random,blind}.json (``looking evaluate`` output).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from looking.analysis.stats import paired_t
from looking.analysis.table import same_episodes
from looking.evaluation.baselines import ORACLE_POSES, oracle_best_pose

ROWS = ("ours", "geometric", "random", "blind")


def main(row_dir: Path) -> None:
    poses = {int(p.stem): json.loads(p.read_text()) for p in sorted((row_dir / "oracle-poses").glob("*.json"))}
    rows = {name: json.loads((row_dir / f"{name}.json").read_text()) for name in ROWS if (row_dir / f"{name}.json").exists()}
    reference = next(iter(poses.values()))
    targets = list(reference["per_target"])
    end = {k: {t: np.asarray(p["per_target"][t]["end_L"]) for t in targets} for k, p in poses.items()}
    # paired only if every row and pose played the same hand motions (looking report's rule:
    # Geometric's servoed camera perturbs the hand slightly, so digests agree in the median)
    agree = all(
        same_episodes(reference["per_target"][t]["hand_digest"], r["per_target"][t]["hand_digest"])
        for r in [*rows.values(), *poses.values()]
        for t in targets
    )
    print(f"poses measured: {sorted(poses)} of {len(ORACLE_POSES)}; same episodes in every row and pose: {agree}\n")
    print("| pose (azimuth, elevation, distance, yaw) | " + " | ".join(targets) + " |")
    print("|---|" + "---|" * len(targets))
    for k in sorted(poses):
        pose = ", ".join(f"{v:.2f}" for v in ORACLE_POSES[k])
        print(f"| {k}: ({pose}) | " + " | ".join(f"{end[k][t].mean():.3f}" for t in targets) + " |")
    best = {t: oracle_best_pose(poses, t) for t in targets}
    print("| best so far | " + " | ".join(f"{end[best[t]][t].mean():.3f} (pose {best[t]})" for t in targets) + " |")
    for name, row in rows.items():
        cells = []
        for t in targets:
            r = paired_t(np.asarray(row["per_target"][t]["end_L"]), end[best[t]][t])
            cells.append(f"{r['mean_diff']:+.3f} (p = {r['p']:.2g})")
        print(f"| {name} - best | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
