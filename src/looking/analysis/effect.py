"""Time to effect: the earliest point of a run at which its camera policy measurably looks.

The test is the demo's improvement test (paper figure 4a): on every target, the improvement
of the target's L over a noise-free episode under the run's policy beats the random-action
policy's and the still camera's, each by a two-sided paired t-test at ``alpha``, on the same
episodes (same evaluation seed) and with the same predictor, the one saved at that point.
The points are the run's milestones (``RunConfig.milestone_every_steps``) and its latest
checkpoint; each point's three evaluations are kept in ``RUN_DIR/eval/effect/`` so that an
interrupted scan continues where it stopped.

A policy can pass at one point and fail at the next (it has not yet settled on a view), so a
scan reports two points: the first that passes, and the first from which every later point
evaluated passes too (``stable_from``), the one a step budget should be set from.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from looking.analysis.stats import paired_t, same_episodes
from looking.errors import ConfigError, InputError, MissingInput
from looking.evaluation.rollouts import evaluate_run
from looking.training.checkpoint import latest_checkpoint, milestones, step_of, write_atomic_text

#: The policies each point is evaluated with: the run's, a uniform random one, a still camera.
EFFECT_POLICIES: tuple[str, ...] = ("agent", "random", "zero")
#: What can stand as "the run's" policy: its own, or its weight average (``AgentConfig.eval_ema_rate``).
AGENT_POLICIES: tuple[str, ...] = ("agent", "ema")


def effect_at(results: dict[str, dict[str, Any]], alpha: float = 0.05, targets: tuple[str, ...] | None = None) -> dict[str, Any]:
    """The improvement tests of one point from its three evaluations (by policy).

    Returns ``{"per_target": {name: {"vs_random_policy": test, "vs_still_camera": test,
    "passes": bool, "ends_at": [x, y, z], "end_spread_m": float, "end_in_view": float}},
    "passes": bool,
    "env_steps", "wall_s", "updates", "checkpoint"}``; the point passes when every target in
    ``targets`` does (default: every target). ``ends_at`` is the mean end camera position of
    the policy's episodes (world frame, m), ``end_spread_m`` their root-mean-square distance
    from it and ``end_in_view`` the fraction that end with the target in the image: a policy
    that has settled on a view ends at one point, and one that passes and then fails has
    usually moved, spread out or turned away (docs/notebook/cpu-demo.md).
    """
    agent = results["agent"]
    unknown = set(targets or ()) - set(agent["per_target"])
    if unknown:
        raise ConfigError(f"targets {sorted(unknown)} are not the run's; allowed {', '.join(agent['per_target'])}")
    per_target = {}
    for name, rec in agent["per_target"].items():
        imp = rec["improvement"]
        digests = {role: r["per_target"][name].get("hand_digest") for role, r in results.items()}
        if any(d is None or not same_episodes(d, digests["agent"]) for d in digests.values()):
            raise InputError(
                f"{name}: the agent, random-action and still-camera evaluations did not play the same episodes "
                "(hand digests differ or are missing); evaluate them again with this version"
            )
        tests = {
            "vs_random_policy": paired_t(imp, results["random"]["per_target"][name]["improvement"]),
            "vs_still_camera": paired_t(imp, results["zero"]["per_target"][name]["improvement"]),
        }
        passes = all(t["mean_diff"] > 0 and t["p"] < alpha for t in tests.values())
        ends = np.asarray(rec["end_camera_pos"], dtype=float)
        where = {
            "ends_at": [round(float(x), 3) for x in ends.mean(0)],
            "end_spread_m": round(float(np.sqrt(((ends - ends.mean(0)) ** 2).sum(1).mean())), 3),
            # the widest scale's; a camera can end at the same place turned away from the target
            "end_in_view": round(float(np.asarray(rec["end_visible"], bool)[:, 0].mean()), 3),
        }
        # The per-episode inputs of the tests, so that a reader can recompute them from this file.
        episodes = {"improvement": {role: list(r["per_target"][name]["improvement"]) for role, r in results.items()}, "hand_digest": list(digests["agent"])}
        per_target[name] = {**tests, "passes": passes, **where, "episodes": episodes}
    return {
        "checkpoint": agent["checkpoint"],
        "env_steps": agent["env_steps"],
        "wall_s": agent.get("wall_s"),
        "updates": agent["updates"],
        "per_target": per_target,
        "passes": all(t["passes"] for name, t in per_target.items() if targets is None or name in targets),
    }


def stable_from(points: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The earliest of ``points`` (oldest first) at which the test passes and keeps passing at
    every later point; None when the last point fails (no point has been shown to last)."""
    stable = None
    for point in reversed(points):
        if not point["passes"]:
            break
        stable = point
    return stable


def _when(point: dict[str, Any] | None) -> dict[str, Any] | None:
    return None if point is None else {k: point[k] for k in ("checkpoint", "env_steps", "wall_s", "updates")}


def stable_of(summary: dict[str, Any]) -> dict[str, Any] | None:
    """A scan's ``stable_from`` (for a scan written before the field: from its points)."""
    return summary["stable_from"] if "stable_from" in summary else _when(stable_from(summary["points"]))


def effect_cache_path(point: Path, policy: str, episodes_per_target: int, seed: int, targets: tuple[str, ...] | None = None) -> Path:
    """Where a scan keeps one evaluation of ``point`` (a milestone or checkpoint directory of a
    run) with ``policy``: ``RUN_DIR/eval/effect/``, named by everything that picks its episodes."""
    subset = "" if targets is None else "-" + "+".join(targets)  # a subset's evaluations are other episodes: their own files
    run = point.parent.parent
    return run / "eval" / "effect" / f"{point.parent.name}-{point.name}-{policy}-e{episodes_per_target}-s{seed}{subset}.json"


def effect_summary_path(run_dir: str | Path, policy: str = "agent", scan: dict[str, Any] | None = None) -> Path:
    """Where :func:`time_to_effect` writes a run's latest scan with ``policy``: ``RUN_DIR/eval/
    time_to_effect.json`` for its own policy, ``time_to_effect-ema.json`` for its weight average.
    With ``scan`` (a summary's settings: ``episodes_per_target``, ``seed``, ``from_steps``,
    ``targets``) the copy named by them, ``time_to_effect-ema-e48-s31337-from40000.json``, which
    a scan with other settings does not overwrite."""
    name = "time_to_effect" if policy == "agent" else f"time_to_effect-{policy}"
    if scan is not None:
        name += f"-e{scan['episodes_per_target']}-s{scan['seed']}"
        name += f"-from{scan['from_steps']}" if scan["from_steps"] else ""
        name += "-" + "+".join(scan["targets"]) if scan["targets"] else ""
    return Path(run_dir) / "eval" / f"{name}.json"


def time_to_effect(
    run_dir: str | Path,
    episodes_per_target: int = 24,
    seed: int = 31_337,
    alpha: float = 0.05,
    progress: bool = True,
    from_steps: int = 0,
    targets: tuple[str, ...] | None = None,
    milestones_only: bool = False,
    policy: str = "agent",
) -> dict[str, Any]:
    """Evaluate every milestone (from ``from_steps`` env steps on) and the latest checkpoint
    of a run, oldest first; return each point's tests, the earliest point that passes
    (``first_passing``, None when none does) and the earliest from which every later point
    passes too (``stable_from``, :func:`stable_from`), with their env steps and training
    wall time. Written to
    ``RUN_DIR/eval/time_to_effect.json`` (the latest scan) and to a copy named by the scan's
    settings (:func:`effect_summary_path`), which a scan with other settings leaves alone. With ``from_steps`` the earliest passing point is
    the earliest at or after it (``from_steps`` is recorded). ``targets``: evaluate only
    these targets, and require them to pass (default: all of the run's). ``milestones_only``:
    leave out the latest checkpoint (to follow a run that is still training, milestone by
    milestone, without evaluating whichever periodic checkpoint it happens to hold).
    ``policy``: ``agent``, the run's own policy, or ``ema``, its weight average, tested in
    its place against the same baselines (written to ``RUN_DIR/eval/time_to_effect-ema.json``)."""
    if policy not in AGENT_POLICIES:
        raise ConfigError(f"policy={policy!r} is invalid; allowed {', '.join(repr(p) for p in AGENT_POLICIES)}")
    run = Path(run_dir)
    points = [p for p in milestones(run) if step_of(p) >= from_steps]
    latest = None if milestones_only else latest_checkpoint(run)
    if latest is not None and latest.name not in {p.name for p in points}:
        points.append(latest)
    if not points:
        raise MissingInput(f"{run} has no milestones or checkpoints to evaluate")
    scanned = []
    for point in tqdm(points, desc="time to effect", unit="point", disable=not progress):
        results = {}
        for role in EFFECT_POLICIES:
            evaluated = policy if role == "agent" else role
            path = effect_cache_path(point, evaluated, episodes_per_target, seed, targets)
            if path.exists():
                results[role] = json.loads(path.read_text())
            else:
                results[role] = evaluate_run(str(run), episodes_per_target, evaluated, seed, checkpoint=point, targets=targets)
                write_atomic_text(path, json.dumps(results[role]))
        scanned.append(effect_at(results, alpha, targets))
    first = next((p for p in scanned if p["passes"]), None)
    summary = {
        "run_dir": str(run),
        "policy": policy,
        "episodes_per_target": episodes_per_target,
        "seed": seed,
        "alpha": alpha,
        "from_steps": from_steps,
        "targets": list(targets) if targets else None,
        "points": scanned,
        "first_passing": _when(first),
        "stable_from": _when(stable_from(scanned)),
        "passes_at_end": scanned[-1]["passes"],
    }
    for path in (effect_summary_path(run, policy), effect_summary_path(run, policy, summary)):
        write_atomic_text(path, json.dumps(summary, indent=2))
    return summary


def effect_markdown(summary: dict[str, Any]) -> str:
    """A table of a time-to-effect scan: per point, each target's two improvement tests."""
    who = summary.get("policy", "agent")  # (scans written before ``policy`` was kept are the agent's)
    lines = [
        f"| env steps | wall s | target | {who} - random policy | {who} - still | passes | policy ends at (spread), m | in view at the end |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for point in summary["points"]:
        for name, rec in point["per_target"].items():
            r, z = rec["vs_random_policy"], rec["vs_still_camera"]
            # (scans written before the end positions were kept have none)
            ends = f"({', '.join(f'{x:.2f}' for x in rec['ends_at'])}) ({rec['end_spread_m']:.2f}) | {rec['end_in_view']:.0%}" if "ends_at" in rec else " |"
            lines.append(
                f"| {point['env_steps']} | {point['wall_s']:.0f} | {name} | {r['mean_diff']:+.3f} (p = {r['p']:.2g}) "
                f"| {z['mean_diff']:+.3f} (p = {z['p']:.2g}) | {'yes' if rec['passes'] else 'no'} | {ends} |"
            )
    lines.append("")
    for label, point in (("first passing", summary["first_passing"]), ("passing from then on", stable_of(summary))):
        lines.append(f"{label}: none" if point is None else f"{label}: {point['env_steps']} env steps, {point['wall_s']:.0f} s of training")
    return "\n".join(lines)


def runs_markdown(summaries: dict[str, dict[str, Any]]) -> str:
    """A table of several runs' scans (by name): each run's first passing point, the point
    from which it passes at every later one, and its last point; then the median and the worst
    of the lasting points over the runs (a run with none counts as the worst: not reached)."""
    lines = ["| run | first passing: env steps | passing from then on: env steps | its training wall s | last point |", "|---|---|---|---|---|"]
    lasting = []
    for name, summary in summaries.items():
        first, stable = summary["first_passing"], stable_of(summary)
        lasting.append(math.inf if stable is None else stable["env_steps"])
        cells = [
            "not reached" if first is None else str(first["env_steps"]),
            "not reached" if stable is None else str(stable["env_steps"]),
            "" if stable is None or stable["wall_s"] is None else f"{stable['wall_s']:.0f}",
            str(summary["points"][-1]["env_steps"]) if summary["points"] else "",
        ]
        lines.append(f"| {name} | {' | '.join(cells)} |")
    median, worst = float(np.median(lasting)), max(lasting)

    def steps(x: float) -> str:
        return "not reached" if math.isinf(x) else f"{x:,.0f} env steps"

    lines += ["", f"passing from then on, over {len(lasting)} runs: median {steps(median)}, worst {steps(worst)}"]
    return "\n".join(lines)
