"""Probe: would a camera policy averaged over training settle where the run's own policy
flickers? The agents (torso, policy and critic) of a run's last few milestones are averaged
parameter by parameter (uniform, as stochastic weight averaging does) and evaluated, noise-free,
with the predictor of the last of them, on the same episodes as ``looking time-to-effect``
(so its cached random-action and still-camera evaluations of that point are the baselines).
One JSON line per window:

    python scripts/probe_average.py runs/cpu-demo-s11 --windows 2,3 --at 100000 --seed 31337

A window of 1 is the run's own policy at that point (a check: it repeats the time-to-effect
scan's numbers). Run ``looking time-to-effect RUN --seed S`` first: the baselines come from its
cache.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--at", type=int, required=True, help="env steps of the last milestone (the first at or after it)")
    parser.add_argument("--windows", default="1,2,3", help="comma-separated numbers of milestones to average, ending at --at")
    parser.add_argument("--episodes-per-target", type=int, default=24)
    parser.add_argument("--seed", type=int, default=31_337)
    args = parser.parse_args()

    from looking.analysis.effect import effect_at, effect_cache_path
    from looking.analysis.episodes import load_run
    from looking.evaluation.rollouts import evaluate_learner, milestone_at
    from looking.training.checkpoint import load_state, milestones, step_of

    last = milestone_at(args.run_dir, args.at)
    kept = [p for p in milestones(args.run_dir) if step_of(p) <= step_of(last)]
    windows = [int(w) for w in args.windows.split(",")]
    if max(windows) > len(kept):
        raise SystemExit(f"window {max(windows)}: only {len(kept)} milestones up to {last.name}")
    baselines = {}
    for policy in ("random", "zero"):
        path = effect_cache_path(last, policy, args.episodes_per_target, args.seed)
        if not path.exists():
            raise SystemExit(f"{path} is missing: run looking time-to-effect {args.run_dir} --seed {args.seed} first")
        baselines[policy] = json.loads(path.read_text())
    cfg, learner, state, _, env = load_run(args.run_dir, checkpoint=last)
    env.close()  # (each evaluation builds its own and closes it)
    agents = [load_state(p)["learner"]["agent"] for p in kept[-max(windows) :]]  # each milestone read once
    for window in windows:
        states = agents[-window:]
        averaged = {k: torch.stack([s[k].float() for s in states]).mean(0).to(states[-1][k].dtype) for k in states[-1]}
        learner.agent.load_state_dict(averaged)
        result = evaluate_learner(cfg, learner, "agent", args.episodes_per_target, args.seed)
        result.update(checkpoint=last.name, env_steps=int(state["env_steps"]), wall_s=float(state["wall_s"]), updates=int(state["learner"]["updates"]))
        point = effect_at({"agent": result, **baselines})
        row = {
            "run": str(args.run_dir),
            "at": int(state["env_steps"]),
            "window": [p.name for p in kept[-window:]],
            "passes": point["passes"],
            "per_target": point["per_target"],
        }
        print(json.dumps(row), flush=True)

if __name__ == "__main__":
    main()
