"""Learning curves of Table 1's still rows from one hand, and their paired differences.

Plays one collection of a seed for the rows named (Blind, the random still view, Geometric's
servoed view, Oracle poses), fits each row's predictor as its own job would
(:mod:`looking.evaluation.still_rows`), and at each update count of ``--at`` evaluates every row
on the same held-out episodes (training seed + 10,000, the table's). Prints, per count and
target, each row's mean end L (nats of TD cross-entropy) and the paired difference of every
row against the first (paired t on the same episodes, every hand digest checked). Writes the
per-episode end L and digests with the tests to ``--out`` (JSON).

    python experiments/still_rows_curve.py --preset cpu-paper --rows blind random --episodes 800 \\
        --updates 12000 --at 3000 6000 12000 --seed 12 --out curve.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from looking.analysis.stats import paired_t, same_episodes
from looking.evaluation.baselines import BLIND_POSE, EVAL_SEED_OFFSET, ORACLE_POSES
from looking.evaluation.rollouts import evaluate_learner
from looking.evaluation.still_rows import StillRow, train_still_rows
from looking.presets import preset_config

@dataclasses.dataclass(frozen=True)
class ShiftedRow(StillRow):
    """A probe's variant of a still row: the same camera, its predictor trained with another
    random-shift augmentation (``PredictorConfig.augment_shift``, pixels). Not a Table 1 row:
    the table's rows differ only in where the camera looks."""

    shift: int = 0

    def config(self, base: Any) -> Any:
        cfg = super().config(base)
        return dataclasses.replace(cfg, predictor=dataclasses.replace(cfg.predictor, augment_shift=self.shift))


ROWS = {
    "blind": StillRow("blind", BLIND_POSE),
    "random": StillRow("random"),
    "geometric": StillRow("geometric", look_at_hand=True),
    **{f"oracle-{k}": StillRow(f"oracle-{k}", tuple(p)) for k, p in enumerate(ORACLE_POSES)},
}


def curve(
    preset: str,
    names: list[str],
    episodes: int,
    updates: int,
    at: list[int],
    seed: int,
    episodes_per_target: int,
    targets: tuple[str, ...] | None,
    extra: dict[str, StillRow] | None = None,
    reference: tuple[dict[str, Any], str] | None = None,
) -> dict[str, Any]:
    """Every row's evaluation at every count of ``at``, and the paired differences against the
    first row. ``extra``: still rows of other poses, by name, besides :data:`ROWS`.
    ``reference``: (an earlier curve's result, one of its rows): that row's per-episode values,
    taken as the first row (it must be the same seed, evaluation episodes and counts; every
    digest is checked), so that a probe need not refit a row it has already measured."""
    rows_by_name = {**ROWS, **(extra or {})}
    unknown = [n for n in names if n not in rows_by_name]
    if unknown or len(names) < (1 if reference else 2):
        raise SystemExit(f"--rows: give two or more of {', '.join(rows_by_name)} (got {names})")
    if sorted(set(at)) != sorted(at) or not all(0 < n <= updates for n in at):
        raise SystemExit(f"--at: distinct update counts in 1..{updates} (got {at})")
    cfg = preset_config(preset)
    rows = [rows_by_name[n] for n in names]
    points: dict[int, dict[str, Any]] = {n: {} for n in at}

    def after_update(name: str, done: int, learner: Any) -> None:
        if done in points:
            row_cfg = dataclasses.replace(rows_by_name[name].config(cfg), seed=seed)
            result = evaluate_learner(row_cfg, learner, "zero", episodes_per_target, seed + EVAL_SEED_OFFSET, targets=targets)
            points[done][name] = {t: {"end_L": rec["end_L"], "hand_digest": rec["hand_digest"]} for t, rec in result["per_target"].items()}

    with tempfile.TemporaryDirectory(prefix="still-rows-curve-") as tmp:
        train_still_rows(cfg, rows, episodes, updates, seed, Path(tmp), progress=True, after_update=after_update)
    if reference is not None:
        earlier, ref_name = reference
        if (earlier["preset"], earlier["seed"], earlier["episodes_per_target"]) != (preset, seed, episodes_per_target):
            raise SystemExit(f"--reference: preset {earlier['preset']}, seed {earlier['seed']}, {earlier['episodes_per_target']} episodes per target; not {preset}, {seed}, {episodes_per_target}")
        for n in at:
            row = earlier["points"].get(str(n), {}).get(ref_name)
            if row is None:
                raise SystemExit(f"--reference has no row {ref_name!r} after {n} updates")
            points[n] = {ref_name: row, **points[n]}
        names = [ref_name, *names]
    differences: dict[int, dict[str, Any]] = {}
    first = names[0]
    for n, by_row in points.items():
        differences[n] = {}
        for other in names[1:]:
            for target, rec in by_row[first].items():
                theirs = by_row[other][target]
                if not same_episodes(rec["hand_digest"], theirs["hand_digest"]):
                    raise SystemExit(f"{first} and {other}, {target}: not the same episodes (a bug: the rows watch one hand)")
                differences[n][f"{first} - {other}: {target}"] = paired_t(rec["end_L"], theirs["end_L"])
    return {
        "preset": preset,
        "rows": names,
        "episodes": episodes,
        "updates": updates,
        "seed": seed,
        "eval_seed": seed + EVAL_SEED_OFFSET,
        "episodes_per_target": episodes_per_target,
        "points": {str(n): v for n, v in points.items()},
        "differences": {str(n): v for n, v in differences.items()},
    }


def markdown(result: dict[str, Any]) -> str:
    """Per count: each row's mean end L per target, then the differences against the first row."""
    lines = []
    for n, by_row in result["points"].items():
        targets = list(next(iter(by_row.values())))
        lines += [f"### after {int(n):,} updates", "", "| row | " + " | ".join(targets) + " |", "|---|" + "---|" * len(targets)]
        for name, recs in by_row.items():
            lines.append(f"| {name} | " + " | ".join(f"{sum(recs[t]['end_L']) / len(recs[t]['end_L']):.3f}" for t in targets) + " |")
        lines.append("")
        for key, test in result["differences"][n].items():
            lines.append(f"- {key}: {test['mean_diff']:+.3f} (p = {test['p']:.2g}, n = {test['n']})")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="cpu-paper")
    ap.add_argument("--rows", nargs="+", default=["blind", "random"], help=f"two or more of {', '.join(ROWS)}; differences are against the first")
    ap.add_argument("--episodes", type=int, required=True, help="training episodes per row (one collection for all)")
    ap.add_argument("--updates", type=int, required=True, help="predictor updates per row")
    ap.add_argument("--at", type=int, nargs="+", required=True, help="update counts at which every row is evaluated")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes-per-target", type=int, default=24)
    ap.add_argument("--targets", nargs="*", default=None, help="evaluate only these targets (default: all)")
    ap.add_argument("--out", type=Path, default=None, help="JSON with the per-episode values and the tests")
    ap.add_argument(
        "--pose", nargs=5, action="append", default=[], metavar=("NAME", "AZ", "EL", "DIST", "YAW"),
        help="a still row of another pose (camera bot joints), usable in --rows; repeatable",
    )
    ap.add_argument(
        "--shift", nargs=2, action="append", default=[], metavar=("ROW", "PIXELS"),
        help="a probe row ROW-sPIXELS: ROW's camera, its predictor's random shift PIXELS (usable in --rows); repeatable",
    )
    ap.add_argument(
        "--reference", nargs=2, default=None, metavar=("JSON", "ROW"),
        help="take ROW's per-episode values from an earlier --out of the same seed as the first row, instead of refitting it",
    )
    args = ap.parse_args(argv)
    extra: dict[str, StillRow] = {p[0]: StillRow(p[0], tuple(float(x) for x in p[1:])) for p in args.pose}
    for base_name, pixels in args.shift:
        if base_name not in ROWS:
            raise SystemExit(f"--shift: {base_name!r} is not one of {', '.join(ROWS)}")
        base = ROWS[base_name]
        extra[f"{base_name}-s{pixels}"] = ShiftedRow(f"{base_name}-s{pixels}", base.pose, base.look_at_hand, shift=int(pixels))
    targets = tuple(args.targets) if args.targets else None
    reference = None if args.reference is None else (json.loads(Path(args.reference[0]).read_text()), args.reference[1])
    result = curve(args.preset, args.rows, args.episodes, args.updates, args.at, args.seed, args.episodes_per_target, targets, extra, reference)
    result["poses"] = {name: list(row.pose) for name, row in extra.items() if row.pose is not None}
    result["shifts"] = {name: row.shift for name, row in extra.items() if isinstance(row, ShiftedRow)}
    if args.reference is not None:
        result["reference"] = {"file": args.reference[0], "row": args.reference[1]}
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result))
    sys.stdout.write(markdown(result))


if __name__ == "__main__":
    main()
