"""How much of a trained agent's error comes from its moving camera (Table 1's gap to the Oracle).

For a trained run and its targets, on the same held-out episodes (every hand digest checked),
per target:

* ``agent``: the run's policy and predictor, as ``looking evaluate`` scores them;
* ``held``: the run's own predictor with the camera held still, for the whole episode, at the
  agent's typical end view for that target (the medoid of ``agent``'s end poses,
  :func:`looking.evaluation.baselines.agent_end_poses`);
* ``still``: a predictor trained only on still episodes at that view (one collection for every
  target's view, :mod:`looking.evaluation.still_rows`), scored there: the Oracle's agent-view row
  at a probe's budget (``--episodes``, ``--updates``; ``--no-still`` skips it).

The paired steps split the gap: ``agent - held`` is what the moving camera costs the same
predictor at the view the agent ends in; ``held - still`` is what the predictor's training data
cost it (the agent's replay, which moves, against still episodes at that view). Writes the
per-episode end L, digests and poses with the tests to ``--out`` (JSON) and prints Markdown:

    python experiments/moving_camera_cost.py runs/cpu-paper-s11 --targets wrist_flexion wrist_deviation \\
        --episodes-per-target 24 --episodes 800 --updates 6000 --out cost.json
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

from looking.analysis.stats import paired_t, same_episodes
from looking.evaluation.baselines import EVAL_SEED_OFFSET, agent_end_poses
from looking.evaluation.rollouts import evaluate_learner, evaluation_policy, load_run, milestone_at
from looking.evaluation.still_rows import StillRow, train_still_rows
from looking.training.checkpoint import write_atomic_text


def _record(result: dict[str, Any], target: str) -> dict[str, Any]:
    rec = result["per_target"][target]
    return {"end_L": rec["end_L"], "hand_digest": rec["hand_digest"]}


def moving_camera_cost(
    run_dir: str | Path,
    targets: tuple[str, ...] | None,
    episodes_per_target: int,
    still_episodes: int,
    still_updates: int,
    seed: int | None = None,
    state_dir: Path | None = None,
    milestone: int | None = None,
) -> dict[str, Any]:
    """The three evaluations and their paired steps, per target (see the module's docstring).
    ``seed``: the held-out environment seed (default: the run's seed + 10,000, Table 1's);
    ``still_updates`` 0: no still-trained predictor; ``state_dir``: where its collection and fit
    are kept, so that an interrupted call continues (default: a temporary directory);
    ``milestone``: the run's milestone at or after that many env steps instead of its latest
    checkpoint."""
    checkpoint = None if milestone is None else milestone_at(run_dir, milestone)
    cfg, learner, state, checkpoint, env = load_run(run_dir, checkpoint=checkpoint)
    env.close()
    chosen = tuple(targets or cfg.env.target_sensors)
    eval_seed = cfg.seed + EVAL_SEED_OFFSET if seed is None else seed
    # Each evaluation covers every chosen target, in the run's order, so that episode k of a
    # target is the same episode in all three (evaluate_policy pairs evaluations of the same
    # targets). The agent as `looking evaluate` scores it: the run's evaluation policy.
    agent = evaluate_learner(cfg, learner, evaluation_policy(cfg), episodes_per_target, eval_seed, targets=chosen, progress=True)
    poses = agent_end_poses(agent, chosen)
    rows: dict[str, Any] = {t: {"pose": list(poses[t]), "agent": _record(agent, t)} for t in chosen}
    for t in chosen:
        held_cfg = dataclasses.replace(cfg, env=cfg.env.replace(camera_pose=poses[t]))
        rows[t]["held"] = _record(evaluate_learner(held_cfg, learner, "zero", episodes_per_target, eval_seed, targets=chosen, progress=True), t)
    if still_updates:
        still = [StillRow(f"agent-{t}", poses[t]) for t in chosen]
        keep = tempfile.TemporaryDirectory(prefix="moving-camera-cost-") if state_dir is None else contextlib.nullcontext(state_dir)
        with keep as directory:
            learners = train_still_rows(cfg, still, still_episodes, still_updates, cfg.seed, Path(directory), progress=True)
        for t, row in zip(chosen, still):
            row_cfg = dataclasses.replace(row.config(cfg), seed=cfg.seed)
            rows[t]["still"] = _record(evaluate_learner(row_cfg, learners[row.name], "zero", episodes_per_target, eval_seed, targets=chosen), t)
    steps: dict[str, Any] = {}
    for t, rec in rows.items():
        names = [n for n in ("agent", "held", "still") if n in rec]
        for a, b in zip(names, names[1:]):
            if not same_episodes(rec[a]["hand_digest"], rec[b]["hand_digest"]):
                raise SystemExit(f"{t}: {a} and {b} did not see the same episodes (a bug: the hand does not depend on the camera)")
            steps[f"{t}: {a} - {b}"] = paired_t(rec[a]["end_L"], rec[b]["end_L"])
    return {
        "run_dir": str(run_dir),
        "preset": cfg.preset,
        "seed": cfg.seed,
        "checkpoint": checkpoint.name,
        "env_steps": int(state["env_steps"]),
        "eval_seed": eval_seed,
        "episodes_per_target": episodes_per_target,
        "still_budget": {"episodes": still_episodes, "updates": still_updates} if still_updates else None,
        "targets": rows,
        "steps": steps,
    }


def markdown(result: dict[str, Any]) -> str:
    """Per target: the pose, each evaluation's mean end L, then the paired steps."""
    lines = ["| target | end view (az, el, dist, yaw) | agent | held (its predictor, still) | still-trained |", "|---|---|---|---|---|"]
    for t, rec in result["targets"].items():
        mean = {n: f"{sum(rec[n]['end_L']) / len(rec[n]['end_L']):.3f}" if n in rec else "-" for n in ("agent", "held", "still")}
        pose = ", ".join(f"{x:.2f}" for x in rec["pose"])
        lines.append(f"| {t} | ({pose}) | {mean['agent']} | {mean['held']} | {mean['still']} |")
    lines.append("")
    lines += [f"- {key}: {test['mean_diff']:+.3f} ± {test['se']:.3f} (p = {test['p']:.2g}, n = {test['n']})" for key, test in result["steps"].items()]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--targets", nargs="+", default=None, help="evaluate only these targets (default: all of the run's)")
    ap.add_argument("--episodes-per-target", type=int, default=24)
    ap.add_argument("--seed", type=int, default=None, help="held-out environment seed (default: the run's seed + 10,000)")
    ap.add_argument("--milestone", type=int, default=None, help="the run's milestone at or after this many env steps (default: its latest checkpoint)")
    ap.add_argument("--episodes", type=int, default=800, help="still episodes of the still-trained predictor (one collection for all targets' views)")
    ap.add_argument("--updates", type=int, default=6000, help="its predictor updates")
    ap.add_argument("--no-still", action="store_true", help="skip the still-trained predictor (agent - held only)")
    ap.add_argument("--state-dir", type=Path, default=None, help="keep its collection and fit here, so that an interrupted call resumes; removed once --out is written")
    ap.add_argument("--out", type=Path, default=None, help="JSON with the per-episode values and the tests")
    args = ap.parse_args(argv)
    if not (args.run_dir / "config.json").exists():
        raise SystemExit(f"{args.run_dir} is not a run directory (no config.json)")
    result = moving_camera_cost(
        args.run_dir, tuple(args.targets) if args.targets else None, args.episodes_per_target, args.episodes, 0 if args.no_still else args.updates,
        args.seed, args.state_dir, args.milestone,
    )
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        write_atomic_text(args.out, json.dumps(result))
        if args.state_dir is not None:
            shutil.rmtree(args.state_dir, ignore_errors=True)
    sys.stdout.write(markdown(result))


if __name__ == "__main__":
    main()
