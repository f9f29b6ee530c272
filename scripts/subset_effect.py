"""The paired tests of a time-to-effect scan on the first N of its episodes per target.

A milestone evaluated on 48 episodes per target holds, as its first 24, the episodes of a
24-episode scan with the same evaluation seed; this prints both tests (agent minus the
random-action policy, agent minus the still camera; two-sided paired t) on the first N, from
the per-episode files that ``looking time-to-effect`` keeps in ``RUN/eval/effect/``.

    python scripts/subset_effect.py RUN --episodes 24 [--policy ema] [--per-target 48]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from scipy.stats import ttest_rel


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--episodes", type=int, default=24, help="how many of each target's first episodes")
    ap.add_argument("--policy", default="ema", help="the evaluated policy's file tag (ema or agent)")
    ap.add_argument("--per-target", type=int, default=48, help="episodes per target of the scan's files")
    ap.add_argument("--seed", type=int, default=31337, help="the scan's evaluation seed")
    args = ap.parse_args()
    effect = args.run_dir / "eval" / "effect"
    tag = f"e{args.per_target}-s{args.seed}"
    files = sorted(effect.glob(f"milestones-step_*-{args.policy}-{tag}.json"))
    if not files:
        raise SystemExit(f"no {args.policy} scan with {tag} in {effect}")
    for f in files:
        step = f.name.split("-")[1]
        runs = {p: json.loads((effect / f.name.replace(f"-{args.policy}-", f"-{p}-")).read_text()) for p in ("random", "zero")}
        agent = json.loads(f.read_text())
        cells = []
        for target, res in agent["per_target"].items():
            a = res["improvement"][: args.episodes]
            tests = []
            for p in ("random", "zero"):
                b = runs[p]["per_target"][target]["improvement"][: args.episodes]
                t = ttest_rel(a, b)
                diff = sum(x - y for x, y in zip(a, b)) / len(a)
                tests.append(f"{diff:+.3f} (p = {t.pvalue:.2g})")
            cells.append(f"{target}: " + " / ".join(tests))
        print(f"{step} first {args.episodes}: " + " | ".join(cells))


if __name__ == "__main__":
    main()
