"""Where each time-to-effect scan's policies end, against the camera bot's joint box, and
whether the targets pass there: is a late or failing target one whose policy ends inside the
box rather than at a corner?

The bot's elevation joint spans [0, pi] about the hand's centre and its distance [0.2, 2] m,
so the views "level with the hand at the nearest distance" on either side (elevation 0 or pi,
distance 0.2) are corners of the joint box that a saturated velocity policy reaches and the
joint limits hold; a view raised above the hand (the paper's top-down view of deviation) is
inside it and must be held by velocities that fall to zero there. A scan's end position is
the mean end camera position over its episodes (``ends_at``); this computes its distance from
the hand's centre and its elevation above the horizontal, and calls it a corner when they are
within ``--distance-tol`` m of the nearest distance and ``--elevation-tol`` degrees of level
(episodes split between the two corners average to a point nearer the centre: not a corner).

    python scripts/corner_table.py SCAN.json [SCAN.json ...] [--one-per-run] [--from-steps N]

Prints a line per (scan, target) at the scan's last point, then, over the scans' last points
where wrist flexion passes (the predictor has started to read the pixels), the counts of
wrist deviation passing at a corner and inside the box, with Fisher's exact test.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from scipy.stats import fisher_exact

from looking.config import CAMBOT_RANGES, PRESETS
from looking.env.scene import build_scene


def view_of(end: list[float], center: np.ndarray) -> tuple[float, float]:
    """Distance (m) from the hand's centre and elevation above the horizontal (degrees)."""
    rel = np.asarray(end, dtype=float) - center
    r = float(np.linalg.norm(rel))
    return r, math.degrees(math.asin(max(-1.0, min(1.0, rel[2] / r)))) if r > 0 else 0.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scans", nargs="+", type=Path, help="time_to_effect JSON files (with ends_at)")
    ap.add_argument("--distance-tol", type=float, default=0.05, help="m from the nearest distance still called a corner")
    ap.add_argument("--elevation-tol", type=float, default=10.0, help="degrees from level still called a corner")
    ap.add_argument("--preset", default="cpu-demo", help="the preset whose scene gives the hand's centre")
    ap.add_argument("--one-per-run", action="store_true", help="of several scans of one run and policy, keep the one that reaches furthest")
    ap.add_argument("--from-steps", type=int, default=0, help="leave out scans whose last point is before this many env steps")
    args = ap.parse_args()
    scans = [(path, json.loads(path.read_text())) for path in args.scans]
    scans = [(path, scan) for path, scan in scans if scan["points"] and scan["points"][-1]["env_steps"] >= args.from_steps]
    if args.one_per_run:  # one run's scans are not independent: keep its averaged policy's, then the furthest

        def rank(scan: dict) -> tuple[bool, int]:
            return scan.get("policy", "agent") == "ema", scan["points"][-1]["env_steps"]

        kept: dict[str, tuple[Path, dict]] = {}
        for path, scan in scans:
            key = scan.get("run_dir", str(path))  # (early scans kept no run_dir)
            if key not in kept or rank(scan) > rank(kept[key][1]):
                kept[key] = (path, scan)
        scans = list(kept.values())
    _, ids = build_scene(PRESETS[args.preset].env)
    center, nearest = np.asarray(ids.hand_center, dtype=float), CAMBOT_RANGES[2][0]
    counts = {(corner, passes): 0 for corner in (True, False) for passes in (True, False)}
    print(f"hand centre {np.round(center, 3).tolist()}; corner: within {args.distance_tol} m of {nearest} m and {args.elevation_tol} deg of level\n")
    print("| scan | env steps | target | distance m | elevation deg | spread m | corner | passes |")
    print("|---|---|---|---|---|---|---|---|")
    for path, scan in scans:
        last = scan["points"][-1]
        cells = last["per_target"]
        if any("ends_at" not in rec for rec in cells.values()):
            continue  # (scans written before the end positions were kept)
        corner_of = {}
        for target, rec in cells.items():
            r, elev = view_of(rec["ends_at"], center)
            # (a mean between the two corners lies nearer the centre: not a corner)
            corner_of[target] = abs(r - nearest) <= args.distance_tol and abs(elev) <= args.elevation_tol
            print(
                f"| {path.name} | {last['env_steps']} | {target} | {r:.2f} | {elev:+.0f} | {rec['end_spread_m']:.2f} "
                f"| {'yes' if corner_of[target] else 'no'} | {'yes' if rec['passes'] else 'no'} |"
            )
        if cells.get("wrist_flexion", {}).get("passes") and "wrist_deviation" in cells:
            counts[(corner_of["wrist_deviation"], cells["wrist_deviation"]["passes"])] += 1
    table = [[counts[(True, True)], counts[(True, False)]], [counts[(False, True)], counts[(False, False)]]]
    odds, p = fisher_exact(table)
    print(
        f"\nwrist deviation where flexion passes: at a corner {table[0][0]} pass, {table[0][1]} fail; "
        f"inside the box {table[1][0]} pass, {table[1][1]} fail (Fisher's exact test p = {p:.2g})"
    )


if __name__ == "__main__":
    main()
