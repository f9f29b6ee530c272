"""Learning curves of Table 1's still rows from one hand, and their paired differences.

Plays one collection of a seed for the rows named (Blind, the random still view, Geometric's
servoed view, Oracle poses), fits each row's predictor as its own job would
(:mod:`looking.evaluation.still_rows`), and at each update count of ``--at`` evaluates every row
on the same held-out episodes (training seed + 10,000, the table's). Prints, per count and
target, each row's mean end L (nats of TD cross-entropy) and the paired difference of every
row against the first (paired t on the same episodes, every hand digest checked). Writes the
per-episode end L, digests and end-of-episode visibility with the tests to ``--out`` (JSON);
for a random-view row, the difference is also split by whether its view shows the target at the
episode's end.

Each row's end L after each count is also paired against its own end L after the last count
(``against_last``: whether a fit is done before its budget), and with ``--against`` against the
same row of an earlier curve with another number of training episodes (whether a smaller
collection loses anything); ``--show`` prints a written result.

Probe rows change the predictor, not the camera (``--shift``, ``--variant``), and
``--reference`` takes rows already measured on the same seed instead of refitting them:

    python experiments/still_rows_curve.py --preset cpu-paper --rows blind random --episodes 800 \\
        --updates 12000 --at 3000 6000 12000 --seed 12 --out curve.json
    python experiments/still_rows_curve.py --preset cpu-paper --rows random-lr3e-4 \\
        --variant random-lr3e-4 random learning_rate=3e-4 --episodes 800 --updates 12000 \\
        --at 3000 6000 12000 --seed 12 --reference curve.json blind
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from looking.analysis.stats import paired_t, same_episodes
from looking.evaluation.baselines import BLIND_POSE, EVAL_SEED_OFFSET, ORACLE_POSES
from looking.evaluation.rollouts import evaluate_learner
from looking.evaluation.still_rows import StillRow, train_still_rows
from looking.presets import preset_config
from looking.training.checkpoint import write_atomic_text


@dataclasses.dataclass(frozen=True)
class VariantRow(StillRow):
    """A probe's variant of a still row: the same camera, its predictor configured otherwise
    (``predictor``: ``PredictorConfig`` fields and values, e.g. ``augment_shift`` or
    ``learning_rate``). Not a Table 1 row: the table's rows differ only in where the camera
    looks."""

    predictor: tuple[tuple[str, Any], ...] = ()

    def config(self, base: Any) -> Any:
        cfg = super().config(base)
        return dataclasses.replace(cfg, predictor=dataclasses.replace(cfg.predictor, **dict(self.predictor)))


def probe_config(preset: str, target_sensors: list[str] | tuple[str, ...] | None = None) -> Any:
    """The preset's config, with the predictor's targets replaced where given (the agent's
    per-target reward contrast goes with the preset's targets; still rows have no reward)."""
    cfg = preset_config(preset)
    if not target_sensors:
        return cfg
    return dataclasses.replace(cfg, env=cfg.env.replace(target_sensors=tuple(target_sensors)), agent=dataclasses.replace(cfg.agent, reward_contrast=()))


def predictor_setting(text: str) -> tuple[str, Any]:
    """``FIELD=VALUE`` of ``PredictorConfig``, the value typed as the field's default
    (``torso_channels=16,32,32``, ``learning_rate=3e-4``)."""
    from looking.config import PredictorConfig

    name, sep, value = text.partition("=")
    default = getattr(PredictorConfig(), name, None) if sep else None
    if default is None:
        raise SystemExit(f"--variant: {text!r} is not FIELD=VALUE of a PredictorConfig field")
    if isinstance(default, tuple):
        return name, tuple(int(v) for v in value.split(",") if v)
    return name, type(default)(value)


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
    reference: tuple[dict[str, Any], str | list[str]] | None = None,
    target_sensors: tuple[str, ...] | None = None,
    state_dir: Path | None = None,
) -> dict[str, Any]:
    """Every row's evaluation at every count of ``at``, and the paired differences against the
    first row. ``extra``: still rows of other poses, by name, besides :data:`ROWS`.
    ``reference``: (an earlier curve's result, one or more of its rows): those rows' per-episode
    values, taken as the first rows, the first of them the one every row is paired against (it
    must be the same seed, evaluation episodes and counts; every digest is checked), so that a
    probe need not refit rows it has already measured.
    ``target_sensors``: the predictor's targets instead of the preset's (which sensors a view
    lets it read). ``state_dir``: where the collection, the fits' checkpoints and the points
    evaluated so far are kept, so that a call interrupted after hours continues where it stopped
    (the same arguments are required; default: a temporary directory, nothing resumable)."""
    rows_by_name = {**ROWS, **(extra or {})}
    unknown = [n for n in names if n not in rows_by_name]
    if unknown or len(names) < (1 if reference else 2):
        raise SystemExit(f"--rows: give two or more of {', '.join(rows_by_name)} (got {names})")
    if sorted(set(at)) != sorted(at) or not all(0 < n <= updates for n in at):
        raise SystemExit(f"--at: distinct update counts in 1..{updates} (got {at})")
    if reference is not None and isinstance(reference[1], str):
        reference = (reference[0], [reference[1]])
    if reference is not None:  # checked before any work
        earlier = reference[0]
        mine = (preset, seed, episodes, episodes_per_target)
        if (earlier["preset"], earlier["seed"], earlier["episodes"], earlier["episodes_per_target"]) != mine:
            raise SystemExit(
                f"--reference: preset {earlier['preset']}, seed {earlier['seed']}, {earlier['episodes']} training episodes, "
                f"{earlier['episodes_per_target']} per target held out; not {', '.join(map(str, mine))}"
            )
        missing = [(r, n) for r in reference[1] for n in at if r not in earlier["points"].get(str(n), {})]
        if missing:
            raise SystemExit(f"--reference has no row {missing[0][0]!r} after {missing[0][1]} updates")
        clash = [r for r in reference[1] if r in names]
        if clash:
            raise SystemExit(f"--reference rows {clash} are also in --rows: give each row once")
    cfg = probe_config(preset, target_sensors)
    if reference is not None:
        evaluated = set(targets or cfg.env.target_sensors)
        theirs = {t for n in at for r in reference[1] for t in reference[0]["points"][str(n)][r]}
        if theirs != evaluated:
            raise SystemExit(f"--reference evaluated {sorted(theirs)}; this run evaluates {sorted(evaluated)} (give the same --targets)")
    rows = [rows_by_name[n] for n in names]
    points: dict[int, dict[str, Any]] = {n: {} for n in at}
    run_args = {"preset": preset, "rows": names, "episodes": episodes, "updates": updates, "at": at, "seed": seed,
                "episodes_per_target": episodes_per_target, "targets": None if targets is None else list(targets),
                "target_sensors": None if target_sensors is None else list(target_sensors),
                "extra": {n: repr(r) for n, r in (extra or {}).items() if n in names}}
    points_file = None if state_dir is None else Path(state_dir) / "points.json"
    if points_file is not None and points_file.exists():  # a resumed call: the points already evaluated
        saved = json.loads(points_file.read_text())
        if saved["args"] != run_args:
            raise SystemExit(f"--state-dir {state_dir} holds a curve with other arguments ({saved['args']}); give another directory")
        points = {int(n): v for n, v in saved["points"].items()}

    def after_update(name: str, done: int, learner: Any) -> None:
        if done in points:
            row_cfg = dataclasses.replace(rows_by_name[name].config(cfg), seed=seed)
            result = evaluate_learner(row_cfg, learner, "zero", episodes_per_target, seed + EVAL_SEED_OFFSET, targets=targets)
            points[done][name] = {
                t: {"end_L": rec["end_L"], "hand_digest": rec["hand_digest"], "end_visible": [bool(v[0]) for v in rec["end_visible"]]}
                for t, rec in result["per_target"].items()
            }
            if points_file is not None:
                write_atomic_text(points_file, json.dumps({"args": run_args, "points": {str(k): v for k, v in points.items()}}))

    keep = tempfile.TemporaryDirectory(prefix="still-rows-curve-") if state_dir is None else contextlib.nullcontext(state_dir)
    with keep as directory:
        train_still_rows(cfg, rows, episodes, updates, seed, Path(directory), progress=True, after_update=after_update)
    missing = [(n, r) for n in at for r in names if r not in points[n]]
    if missing:  # a fit resumed past a count whose point was never saved: cannot be recomputed
        raise SystemExit(f"--state-dir {state_dir}: no evaluation saved for {missing}; start with a fresh directory")
    if reference is not None:
        earlier, ref_names = reference
        for n in at:
            points[n] = {**{r: earlier["points"][str(n)][r] for r in ref_names}, **points[n]}
        names = [*ref_names, *names]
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
    by_count = {str(n): v for n, v in points.items()}
    return {
        "preset": preset,
        "target_sensors": list(cfg.env.target_sensors),
        "rows": names,
        "episodes": episodes,
        "updates": updates,
        "seed": seed,
        "eval_seed": seed + EVAL_SEED_OFFSET,
        "episodes_per_target": episodes_per_target,
        "points": by_count,
        "differences": {str(n): v for n, v in differences.items()},
        "against_last": against_last({"points": by_count}),
    }


def against_last(result: dict[str, Any]) -> dict[str, Any]:
    """Each row's end L after each count minus its end L after the last count, paired on the
    same held-out episodes (every digest checked), per row and target: whether a row's fit is
    done before its whole budget (a difference not above zero: the fewer updates lose nothing)."""
    counts = sorted(result["points"], key=int)
    last = result["points"][counts[-1]]
    out: dict[str, Any] = {}
    for n in counts[:-1]:
        out[n] = {}
        for row, recs in result["points"][n].items():
            for target, rec in recs.items():
                end = last[row][target]
                if not same_episodes(rec["hand_digest"], end["hand_digest"]):
                    raise SystemExit(f"{row}, {target}: the episodes after {n} and {counts[-1]} updates differ")
                out[n][f"{row}: {target}"] = paired_t(rec["end_L"], end["end_L"])
    return out


def same_held_out(earlier: dict[str, Any], preset: str, seed: int, episodes_per_target: int) -> None:
    """Refuse an ``--against`` curve of another preset, seed or number of held-out episodes."""
    mine, theirs = (preset, seed, episodes_per_target), (earlier["preset"], earlier["seed"], earlier["episodes_per_target"])
    if mine != theirs:
        raise SystemExit(f"--against: preset, seed and held-out episodes per target {theirs}; not {mine}")


def against_earlier(result: dict[str, Any], earlier: dict[str, Any]) -> dict[str, Any]:
    """Each row of ``result`` against the same row of ``earlier``, a curve of the same preset,
    seed and held-out episodes with another training budget (its number of episodes), at the
    counts both evaluated: this end L minus the earlier one, paired per row and target (every
    digest checked), and pooled over every row and target of a count (the test with the most
    episodes behind it: whether the smaller collection loses anything)."""
    same_held_out(earlier, result["preset"], result["seed"], result["episodes_per_target"])
    tests: dict[str, Any] = {}
    pooled: dict[str, Any] = {}
    for n, by_row in result["points"].items():
        before = earlier["points"].get(n, {})
        a: list[float] = []
        b: list[float] = []
        for row in (r for r in by_row if r in before):
            for target, rec in by_row[row].items():
                if target not in before[row]:
                    continue
                old = before[row][target]
                if not same_episodes(rec["hand_digest"], old["hand_digest"]):
                    raise SystemExit(f"--against: {row}, {target}: the held-out episodes differ from the earlier curve's")
                tests.setdefault(n, {})[f"{row}: {target}"] = paired_t(rec["end_L"], old["end_L"])
                a += rec["end_L"]
                b += old["end_L"]
        if a:
            pooled[n] = paired_t(a, b)
    if not tests:
        raise SystemExit("--against: no row, target and count in common with the earlier curve")
    return {"episodes": earlier["episodes"], "tests": tests, "pooled": pooled}


def split_by_view(result: dict[str, Any], row: str) -> dict[str, Any]:
    """The first row's end L minus ``row``'s, paired, on the held-out episodes where the target
    is in ``row``'s view at the episode's end and on those where it is not, per count and
    target: whether a predictor beats the first row where its view shows the target and loses
    where it does not (a random still view sees the wrist in about a quarter of episodes)."""
    first = result["rows"][0]
    out: dict[str, Any] = {}
    for n, by_row in result["points"].items():
        out[n] = {}
        for target, rec in by_row[row].items():
            seen = np.asarray(rec["end_visible"], bool)
            ref = by_row[first][target]
            if not same_episodes(ref["hand_digest"], rec["hand_digest"]):
                raise SystemExit(f"{first} and {row}, {target}: not the same episodes")
            a, b = np.asarray(ref["end_L"]), np.asarray(rec["end_L"])
            out[n][target] = {
                part: (paired_t(a[mask].tolist(), b[mask].tolist()) if mask.sum() >= 2 else {"n": int(mask.sum())})
                for part, mask in (("in view", seen), ("out of view", ~seen))
            }
    return out


def end_visibility(
    preset: str, row: StillRow, seed: int, episodes_per_target: int, targets: tuple[str, ...] | None, target_sensors: list[str] | None = None
) -> dict[str, Any]:
    """Per target, whether the target is in ``row``'s view at the end of each held-out episode
    (and the episodes' digests): the held-out episodes played with the still camera and an
    untrained predictor, for a result written before the curves kept it."""
    from looking.env.gym import LookAtEnv
    from looking.learner import Learner

    row_cfg = dataclasses.replace(row.config(probe_config(preset, target_sensors)), seed=seed)
    env = LookAtEnv(row_cfg.env)
    bounds = env.task.sensors.bounds
    env.close()
    result = evaluate_learner(row_cfg, Learner(row_cfg, bounds), "zero", episodes_per_target, seed + EVAL_SEED_OFFSET, targets=targets)
    return {t: {"end_visible": [bool(v[0]) for v in rec["end_visible"]], "hand_digest": rec["hand_digest"]} for t, rec in result["per_target"].items()}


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
        for key, test in result.get("against_last", {}).get(n, {}).items():
            lines.append(f"- {key}: this count - the last: {test['mean_diff']:+.3f} (p = {test['p']:.2g}, n = {test['n']})")
        earlier = result.get("against_earlier", {})
        for key, test in earlier.get("tests", {}).get(n, {}).items():
            lines.append(f"- {key}: these {result['episodes']:,} episodes - the earlier {earlier['episodes']:,}: {test['mean_diff']:+.3f} (p = {test['p']:.2g}, n = {test['n']})")
        if n in earlier.get("pooled", {}):
            test = earlier["pooled"][n]
            lines.append(f"- every row and target pooled: these episodes - the earlier: {test['mean_diff']:+.3f} (p = {test['p']:.2g}, n = {test['n']})")
        for row, by_count in result.get("by_view", {}).items():
            for target, parts in by_count[n].items():
                for part, test in parts.items():
                    if "p" in test:
                        lines.append(f"- {result['rows'][0]} - {row}: {target}, target {part} at the end: {test['mean_diff']:+.3f} (p = {test['p']:.2g}, n = {test['n']})")
        lines.append("")
    return "\n".join(lines)


def add_visibility(path: Path) -> None:
    """:func:`end_visibility` for every random-view row of the result at ``path`` (the same
    view for each: the reset draw), written into it with the in-view split."""
    result = json.loads(path.read_text())
    # written by runs since 2026-12-24; for earlier files, the random row and its shift variants
    random_rows = result.get("random_views") or [n for n in result["rows"][1:] if n == "random" or n.startswith("random-s")]
    if not random_rows:
        raise SystemExit(f"{path}: no random-view row among {result['rows']}")
    targets = tuple(next(iter(next(iter(result["points"].values())).values())))
    seen = end_visibility(result["preset"], ROWS["random"], result["seed"], result["episodes_per_target"], targets, result.get("target_sensors"))
    for by_row in result["points"].values():
        for name in random_rows:
            for target, rec in by_row[name].items():
                if not same_episodes(rec["hand_digest"], seen[target]["hand_digest"]):
                    raise SystemExit(f"{name}, {target}: the replayed episodes are not the evaluation's")
                rec["end_visible"] = seen[target]["end_visible"]
    result["by_view"] = {n: split_by_view(result, n) for n in random_rows}
    path.write_text(json.dumps(result))
    sys.stdout.write(markdown(result))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="cpu-paper")
    ap.add_argument("--rows", nargs="+", default=["blind", "random"], help=f"two or more of {', '.join(ROWS)}; differences are against the first")
    ap.add_argument("--episodes", type=int, help="training episodes per row (one collection for all)")
    ap.add_argument("--updates", type=int, help="predictor updates per row")
    ap.add_argument("--at", type=int, nargs="+", help="update counts at which every row is evaluated")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes-per-target", type=int, default=24)
    ap.add_argument("--targets", nargs="*", default=None, help="evaluate only these targets (default: all)")
    ap.add_argument("--target-sensors", nargs="+", default=None, help="the predictor's target sensors instead of the preset's")
    ap.add_argument("--out", type=Path, default=None, help="JSON with the per-episode values and the tests")
    ap.add_argument(
        "--state-dir", type=Path, default=None,
        help="keep the collection, checkpoints and points here, so that an interrupted run resumes (same arguments); removed once --out is written",
    )
    ap.add_argument(
        "--add-visibility", type=Path, default=None, metavar="JSON",
        help="instead of a run: add the random-view rows' end-of-episode visibility and the in-view split to an earlier --out, and print it",
    )
    ap.add_argument(
        "--show", type=Path, default=None, metavar="JSON",
        help="instead of a run: print an earlier --out, adding each row's steps against its last count (files written before they were kept)",
    )
    ap.add_argument(
        "--pose", nargs=5, action="append", default=[], metavar=("NAME", "AZ", "EL", "DIST", "YAW"),
        help="a still row of another pose (camera bot joints), usable in --rows; repeatable",
    )
    ap.add_argument(
        "--shift", nargs=2, action="append", default=[], metavar=("ROW", "PIXELS"),
        help="a probe row ROW-sPIXELS: ROW's camera, its predictor's random shift PIXELS (usable in --rows); repeatable",
    )
    ap.add_argument(
        "--variant", nargs="+", action="append", default=[], metavar="NAME ROW FIELD=VALUE",
        help="a probe row NAME: ROW's camera, its predictor with these PredictorConfig settings (usable in --rows); repeatable",
    )
    ap.add_argument(
        "--reference", nargs="+", default=None, metavar="JSON ROW",
        help="take these rows' per-episode values from an earlier --out of the same seed, instead of refitting them; the first ROW is the first row",
    )
    ap.add_argument(
        "--against", type=Path, default=None, metavar="JSON",
        help="pair every row with the same row of an earlier --out of the same seed and held-out episodes, but another number of training episodes",
    )
    args = ap.parse_args(argv)
    if args.add_visibility is not None:
        add_visibility(args.add_visibility)
        return
    if args.show is not None:
        result = json.loads(args.show.read_text())
        if "against_last" not in result:
            result["against_last"] = against_last(result)
            args.show.write_text(json.dumps(result))
        sys.stdout.write(markdown(result))
        return
    if args.episodes is None or args.updates is None or args.at is None:
        ap.error("--episodes, --updates and --at are required for a run")
    extra: dict[str, StillRow] = {p[0]: StillRow(p[0], tuple(float(x) for x in p[1:])) for p in args.pose}
    for base_name, pixels in args.shift:
        if base_name not in ROWS:
            raise SystemExit(f"--shift: {base_name!r} is not one of {', '.join(ROWS)}")
        base = ROWS[base_name]
        extra[f"{base_name}-s{pixels}"] = VariantRow(f"{base_name}-s{pixels}", base.pose, base.look_at_hand, predictor=(("augment_shift", int(pixels)),))
    for variant in args.variant:
        if len(variant) < 3:
            ap.error("--variant NAME ROW FIELD=VALUE [FIELD=VALUE ...]")
        name, base_name, *settings = variant
        if base_name not in ROWS:
            raise SystemExit(f"--variant: {base_name!r} is not one of {', '.join(ROWS)}")
        base = ROWS[base_name]
        extra[name] = VariantRow(name, base.pose, base.look_at_hand, predictor=tuple(predictor_setting(t) for t in settings))
    targets = tuple(args.targets) if args.targets else None
    if args.reference is not None and len(args.reference) < 2:
        ap.error("--reference JSON ROW [ROW ...]")
    reference = None if args.reference is None else (json.loads(Path(args.reference[0]).read_text()), args.reference[1:])
    earlier = None if args.against is None else json.loads(args.against.read_text())
    if earlier is not None:  # before any work
        same_held_out(earlier, args.preset, args.seed, args.episodes_per_target)
    result = curve(
        args.preset, args.rows, args.episodes, args.updates, args.at, args.seed, args.episodes_per_target, targets, extra, reference, args.target_sensors,
        args.state_dir,
    )
    result["poses"] = {name: list(row.pose) for name, row in extra.items() if row.pose is not None}
    result["variants"] = {name: dict(row.predictor) for name, row in extra.items() if isinstance(row, VariantRow)}
    if args.reference is not None:
        result["reference"] = {"file": args.reference[0], "rows": args.reference[1:]}
    rows_by_name = {**ROWS, **extra}
    result["random_views"] = [n for n in result["rows"][1:] if n in rows_by_name and rows_by_name[n].pose is None and not rows_by_name[n].look_at_hand]
    result["by_view"] = {n: split_by_view(result, n) for n in result["random_views"]}
    if earlier is not None:
        result["against_earlier"] = {"file": str(args.against), **against_earlier(result, earlier)}
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result))
        if args.state_dir is not None:  # its results are written: the collection and checkpoints go
            shutil.rmtree(args.state_dir)
    sys.stdout.write(markdown(result))


if __name__ == "__main__":
    main()
