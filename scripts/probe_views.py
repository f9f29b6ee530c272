"""Probe: which link fails for a target in the paper's world, the predictor from pixels, the
joint run's predictor at good views, or the critic? Still cameras at fixed poses around the
hand, scored on the same held-out hand motions (one JSON line per pose):

    # predictors trained alone at each pose (the Oracle's way), cpu-paper's networks
    python scripts/probe_views.py alone --poses top,front --episodes 200 --updates 3000
    # a learning curve (scored at each count) of cpu-demo's predictor at a larger batch
    python scripts/probe_views.py alone --preset cpu-demo --poses corner --updates 1000,2000,4000 --batch-size 128
    # a trained run's predictor, and its critic's value of holding still there
    python scripts/probe_views.py run runs/paper/p2 --checkpoint runs/paper/p2/milestones/step_0000120000

Poses are (azimuth, elevation, distance, yaw) about the hand (``EnvConfig.camera_pose``):
elevation pi/2 is straight above; yaw 0 faces the hand. A pose is a name below or four numbers
joined by "/" (``0/0.35/0.3/0``); each row gives the camera's world position there. ``alone``
trains on the preset's five targets (so the predictor's capacity is shared as in the run) and
scores the wrists.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import time
from pathlib import Path

import numpy as np
import torch

POSES: dict[str, tuple[float, float, float, float]] = {
    "top": (0.0, math.pi / 2, 0.3, 0.0),
    "top45": (0.0, 1.1, 0.3, 0.0),
    "top_far": (0.0, math.pi / 2, 0.6, 0.0),
    "front": (0.0, 0.35, 0.3, 0.0),
    "side": (math.pi / 2, 0.35, 0.3, 0.0),
    # where cpu-paper seed 1's policy ends for both wrists: the bot's shortest distance, level
    "corner": (0.0, 0.0, 0.2, 0.0),
}
WRISTS = ("wrist_flexion", "wrist_deviation")


def _pose(name: str, named: dict[str, tuple[float, float, float, float]]) -> tuple[float, float, float, float]:
    """A named pose, or one spelled ``azimuth/elevation/distance/yaw``."""
    if name in named:
        return named[name]
    parts = name.split("/")
    if len(parts) != 4:
        raise SystemExit(f"pose {name!r}: use one of {', '.join(named)} or azimuth/elevation/distance/yaw")
    return tuple(float(x) for x in parts)  # type: ignore[return-value]


def _episode_mean(result: dict, targets: tuple[str, ...], key: str) -> dict[str, float]:
    """Per target, the mean over the evaluated episodes of ``key`` (``end_L``, ``mean_L``)."""
    return {t: float(np.mean(result["per_target"][t][key])) for t in targets}


def _given(config: object, **fields: object) -> object:
    """``config`` with the fields given on the command line (None: the preset's) replaced."""
    return dataclasses.replace(config, **{k: v for k, v in fields.items() if v is not None})


def _score_at(points: set[int], args: argparse.Namespace, cfg: object, info: dict, start: float, done: int, learner: object) -> None:
    """Score a predictor trained alone at its pose after ``done`` updates, if asked for (a
    learning curve from one collection and one fit)."""
    from looking.evaluation.rollouts import evaluate_learner

    if done not in points:
        return
    result = evaluate_learner(cfg, learner, "zero", args.eval_episodes, args.eval_seed, targets=WRISTS)
    row = {**info, "updates": done, "end_L": _episode_mean(result, WRISTS, "end_L")}
    row["per_episode_end_L"] = {t: result["per_target"][t]["end_L"] for t in WRISTS}
    row["wall_s"] = round(time.time() - start, 1)
    print(json.dumps(row), flush=True)


def alone(args: argparse.Namespace) -> None:
    from looking.config import preset_config
    from looking.evaluation.baselines import BLIND_POSE, _fixed_pose
    from looking.evaluation.predictor_only import train_predictor_only

    poses = {**POSES, "blind": BLIND_POSE}
    base = preset_config(args.preset)
    camera = _given(base.env.camera, resolution=args.resolution, fov_deg=args.fov_deg)
    predictor = _given(base.predictor, learning_rate=args.predictor_lr)
    replay = _given(base.replay, batch_size=args.batch_size)
    base = dataclasses.replace(base, env=base.env.replace(camera=camera), predictor=predictor, replay=replay)
    variant = {
        "predictor_lr": predictor.learning_rate,
        "batch_size": replay.batch_size,
        "resolution": camera.resolution,
        "fov_deg": camera.fov_deg,
    }
    points = sorted(int(u) for u in str(args.updates).split(","))
    for name in args.poses.split(","):
        cfg = _fixed_pose(base, base.env.camera.kind, args.seed, _pose(name, poses))
        info = {"probe": "alone", "pose": name, "episodes": args.episodes, **variant}
        score = functools.partial(_score_at, set(points), args, cfg, info, time.time())
        train_predictor_only(cfg, args.episodes, points[-1], seed=args.seed, after_update=score)


def run(args: argparse.Namespace) -> None:
    from looking.analysis.episodes import load_run
    from looking.env.gym import LookAtEnv
    from looking.evaluation.rollouts import evaluate_learner
    from looking.losses import categorical_mean
    from looking.nets.impala import frames_to_input
    from looking.training.actor import Actor, run_episode

    checkpoint = Path(args.checkpoint) if args.checkpoint else None
    cfg, learner, state, checkpoint, env = load_run(args.run_dir, device=torch.device("cpu"), checkpoint=checkpoint)
    env.close()
    names, agent = cfg.env.target_sensors, learner.agent
    for name in args.poses.split(","):
        pose_cfg = dataclasses.replace(cfg, env=cfg.env.replace(camera_pose=_pose(name, POSES)))
        result = evaluate_learner(pose_cfg, learner, "zero", args.eval_episodes, args.eval_seed, targets=WRISTS)
        # The critic's value of this view: frame pairs of a still camera here, with the policy's
        # action and with no action, per wrist target's one-hot (mean over the critic's atoms).
        pose_env = LookAtEnv(pose_cfg.env)
        _, reset_info = pose_env.reset(seed=args.eval_seed)
        actor = Actor(agent, len(names), 0.0, np.random.default_rng(0), policy="zero")
        pairs = []
        for _ in range(args.critic_episodes):
            episode, _ = run_episode(pose_env, actor, explore=False, options={"target_index": 0})
            pairs.append(np.stack([episode.frames[:-1], episode.frames[1:]], 1))
        pose_env.close()
        critic = {}
        with torch.no_grad():
            features = agent.torso(frames_to_input(torch.from_numpy(np.concatenate(pairs))))
            for t in WRISTS:
                one_hot = torch.zeros(len(features), len(names))
                one_hot[:, names.index(t)] = 1.0
                a_pi = agent.policy(features, one_hot)
                q = [
                    categorical_mean(agent.critic(features, one_hot, a), learner.critic_atoms).mean().item()
                    for a in (a_pi, torch.zeros_like(a_pi))
                ]
                critic[t] = {"Q_policy": q[0], "Q_still": q[1], "mean_action": a_pi.mean(0).tolist()}
        row = {"probe": "run", "run": str(args.run_dir), "checkpoint": checkpoint.name, "env_steps": int(state["env_steps"]), "pose": name}
        row["camera_pos"] = [round(float(x), 3) for x in reset_info["camera_pos"]]
        # mean_L: the still camera's per-step L over its episodes, so -mean_L / (1 - gamma) is
        # about the discounted return that the critic's Q_still estimates there (the reward is -L)
        row.update(end_L=_episode_mean(result, WRISTS, "end_L"), mean_L=_episode_mean(result, WRISTS, "mean_L"), critic=critic)
        row["gamma"] = cfg.agent.gamma
        print(json.dumps(row), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    a = sub.add_parser("alone", help="predictors trained alone at fixed poses")
    a.add_argument("--preset", default="cpu-paper")
    a.add_argument("--poses", default="top,front,side,blind")
    a.add_argument("--episodes", type=int, default=200)
    a.add_argument("--updates", default="3000", help="comma-separated update counts to score at (one collection, one fit)")
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--predictor-lr", type=float, default=None, help="default: the preset's")
    a.add_argument("--batch-size", type=int, default=None, help="default: the preset's")
    a.add_argument("--resolution", type=int, default=None, help="default: the preset's")
    a.add_argument("--fov-deg", type=float, default=None, help="default: the preset's")
    r = sub.add_parser("run", help="a run's predictor and critic at fixed poses")
    r.add_argument("run_dir")
    r.add_argument("--checkpoint", default=None, help="a milestone directory (default: the latest checkpoint)")
    r.add_argument("--poses", default="top,top45,top_far,front,side")
    r.add_argument("--critic-episodes", type=int, default=6)
    for p in (a, r):
        p.add_argument("--eval-episodes", type=int, default=16)
        p.add_argument("--eval-seed", type=int, default=10_000)
    args = parser.parse_args()
    torch.set_num_threads(1)
    alone(args) if args.command == "alone" else run(args)


if __name__ == "__main__":
    main()
