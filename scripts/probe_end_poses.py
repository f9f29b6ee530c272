"""Where a policy's noise-free episodes start and end, episode by episode: the probe of
docs/results-cpu-demo.md ("What keeps a deviation policy from settling") behind the
end-spread figure that `looking time-to-effect` reports per target.

    looking evaluate RUN --policy ema --milestone N --episodes-per-target 24 --seed 31337 --out A.json
    looking evaluate RUN --policy zero --milestone N --episodes-per-target 24 --seed 31337 --out Z.json
    python scripts/probe_end_poses.py A.json [Z.json] [--target wrist_deviation]

For each episode: the camera's start and end position (world, m), the end L of the target
(nats of TD cross-entropy), whether the target is in the widest scale's view at the end, and,
given a second evaluation of the same episodes (a baseline such as the still camera), the
improvement of the first over it. Then the end positions grouped by the nearest of the
places where at least three episodes end (within 5 cm), with the mean paired improvement of
each group: which end places lose the paired test.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def _load(path: Path) -> dict:
    data = json.loads(path.read_text())
    if "per_target" not in data:
        raise SystemExit(f"{path}: not a looking evaluate JSON (no per_target)")
    return data["per_target"]


def _groups(ends: np.ndarray, radius: float = 0.05, min_size: int = 3) -> np.ndarray:
    """Label each end position by a greedy grouping: the densest point's neighbours within
    ``radius`` first; groups of fewer than ``min_size`` episodes get label -1."""
    labels = np.full(len(ends), -1)
    left = np.ones(len(ends), bool)
    dist = np.linalg.norm(ends[:, None] - ends[None], axis=-1)
    k = 0
    while left.any():
        counts = ((dist < radius) & left[None]).sum(1) * left
        i = int(counts.argmax())
        members = left & (dist[i] < radius)
        if members.sum() < min_size:
            break
        labels[members] = k
        left &= ~members
        k += 1
    return labels


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("eval_json", type=Path)
    ap.add_argument("baseline_json", type=Path, nargs="?", help="the same episodes under another policy")
    ap.add_argument("--target", action="append", help="target sensor(s) to show (default: every one)")
    args = ap.parse_args()
    runs = _load(args.eval_json)
    base = _load(args.baseline_json) if args.baseline_json else None
    for name, rec in runs.items():
        if args.target and name not in args.target:
            continue
        starts = np.array([t[0] for t in rec["trajectories"]])
        ends = np.array(rec["end_camera_pos"])
        end_L = np.array(rec["end_L"])
        in_view = np.array([v[-1] for v in rec["visible"]])
        diff = None
        if base is not None:
            if base[name]["hand_digest"] != rec["hand_digest"]:
                raise SystemExit(f"{name}: the two evaluations did not play the same episodes (hand digests differ)")
            diff = np.array(base[name]["end_L"]) - end_L
        labels = _groups(ends)
        print(f"\n## {name}: {len(ends)} episodes, end in view {in_view.mean():.2f}")
        print("| episode | start (x, y, z) | end (x, y, z) | group | end L | in view | baseline - this |")
        print("|---|---|---|---|---|---|---|")
        for k in range(len(ends)):
            d = f"{diff[k]:+.3f}" if diff is not None else ""
            s, e = starts[k], ends[k]
            print(f"| {k} | {s[0]:.2f}, {s[1]:.2f}, {s[2]:.2f} | {e[0]:.2f}, {e[1]:.2f}, {e[2]:.2f} | {labels[k]} | {end_L[k]:.3f} | {int(in_view[k])} | {d} |")
        print("\n| group | episodes | mean end (x, y, z) | mean end L | in view | mean baseline - this |")
        print("|---|---|---|---|---|---|")
        for g in sorted(set(labels.tolist())):
            m = labels == g
            c = ends[m].mean(0)
            d = f"{diff[m].mean():+.3f}" if diff is not None else ""
            print(f"| {g if g >= 0 else 'other'} | {m.sum()} | {c[0]:.2f}, {c[1]:.2f}, {c[2]:.2f} | {end_L[m].mean():.3f} | {in_view[m].mean():.2f} | {d} |")


if __name__ == "__main__":
    main()
