"""Figure of time-to-effect scans: per target, the paired improvement differences (agent minus
random-action policy, agent minus still camera) at every milestone of every run, with the
points that pass marked; and a Markdown table of the first passing point per run and of the
first from which every later point passes (``stable_from``).

    python experiments/plot_time_to_effect.py OUT.png RUN_DIR_OR_JSON [...]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from looking.analysis.effect import stable_of  # noqa: E402


def _load(path: str) -> dict:
    p = Path(path)
    return json.loads((p / "eval" / "time_to_effect.json" if p.is_dir() else p).read_text())


def main() -> None:
    out, paths = Path(sys.argv[1]), sys.argv[2:]
    scans = {Path(p).name if Path(p).is_dir() else Path(p).stem: _load(p) for p in paths}
    targets = list(next(iter(scans.values()))["points"][0]["per_target"])
    fig, axes = plt.subplots(2, len(targets), figsize=(5 * len(targets), 7), squeeze=False, sharex=True)
    for col, target in enumerate(targets):
        for row, key in enumerate(("vs_random_policy", "vs_still_camera")):
            ax = axes[row][col]
            for name, scan in scans.items():
                xs = [p["env_steps"] for p in scan["points"]]
                ys = [p["per_target"][target][key]["mean_diff"] for p in scan["points"]]
                es = [1.96 * p["per_target"][target][key]["se"] for p in scan["points"]]
                line = ax.errorbar(xs, ys, yerr=es, marker="o", ms=3, capsize=2, label=name)
                first = scan["first_passing"]
                if first is not None:
                    ax.axvline(first["env_steps"], color=line[0].get_color(), ls=":", lw=1)
            ax.axhline(0, color="k", lw=0.5)
            ax.set_title(f"{target}: agent - {'random policy' if row == 0 else 'still camera'}")
            ax.set_ylabel("improvement difference (nats)")
            if row == 1:
                ax.set_xlabel("env steps")
    axes[0][0].legend(fontsize=7)
    fig.suptitle("Paired improvement differences at each milestone (± 1.96 s.e.); dotted: the first point passing on every target")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print("| run | first passing: env steps | its training wall s | passing from then on: env steps | last point | passes at the end |")
    print("|---|---|---|---|---|---|")
    for name, scan in scans.items():
        first, stable = scan["first_passing"], stable_of(scan)
        cells = [f"{first['env_steps']} | {first['wall_s']:.0f}" if first else "not reached | "]
        cells.append(str(stable["env_steps"]) if stable else "not reached")
        cells.append(str(scan["points"][-1]["env_steps"]))
        print(f"| {name} | {' | '.join(cells)} | {'yes' if scan['passes_at_end'] else 'no'} |")


if __name__ == "__main__":
    main()
