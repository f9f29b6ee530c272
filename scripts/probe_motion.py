"""Probe: does the camera's motion in the training data keep cpu-demo's predictor from reading
the pixels? Predictors trained alone (the preset's predictor, both wrist targets, its rate and
shift) on episodes of the frontal reset collected by different camera policies, then scored
on the same held-out hand motions with a still camera and with the collection's own motion.
One JSON line per (collection, update count):

    python scripts/probe_motion.py --collect still,noise0.3 --episodes 150 --updates 500,1000,2000
    # variants of the predictor on one collection (docs/results-cpu-demo.md, "Why the predictor starts late")
    python scripts/probe_motion.py --collect noise0.3 --episodes 400 --updates 2000,4000 --eval-episodes 24
    python scripts/probe_motion.py --collect noise0.3 --torso 16,32,32 | --mlp 256 | --shift 4 | --weight-decay 0.1
    # the same transitions in twice as many, half as long episodes (held-out scoring unchanged)
    python scripts/probe_motion.py --collect noise0.3 --episodes 800 --episode-seconds 6 --updates 2000,4000 --eval-episodes 24

Collections: ``still`` (the camera holds its reset pose, as compare_views' Random), ``noiseS``
(the untrained agent, which holds nearly still, plus Gaussian noise of S on every action, as
the run's first episodes before the policy learns), ``uniform`` (uniform random actions).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np
import torch

from looking.config import PRESETS
from looking.env.gym import LookAtEnv
from looking.learner import Learner
from looking.replay import Replay
from looking.training.actor import Actor, run_episode
from looking.training.loop import episode_metrics


def _actor(learner: Learner, num_targets: int, collect: str, seed: int) -> tuple[Actor, bool]:
    rng = np.random.default_rng(seed)
    if collect == "still":
        return Actor(learner.agent, num_targets, 0.0, rng, policy="zero"), False
    if collect == "uniform":
        return Actor(learner.agent, num_targets, 0.0, rng, policy="random"), False
    if collect.startswith("noise"):
        return Actor(learner.agent, num_targets, float(collect[5:]), rng, policy="agent"), True
    raise SystemExit(f"--collect {collect!r}: expected still, uniform or noiseS")


def _score(learner: Learner, env: LookAtEnv, actor: Actor, explore: bool, episodes: int, seed: int) -> dict[str, float]:
    """Mean end L and mean L per target over ``episodes`` held-out episodes per target."""
    out: dict[str, float] = {}
    names = env.config.target_sensors
    env.reset(seed=seed)
    actor.rng = np.random.default_rng(seed)
    for index, name in enumerate(names):
        end, mean = [], []
        for _ in range(episodes):
            episode, _ = run_episode(env, actor, explore=explore, options={"target_index": index})
            m = episode_metrics(learner, episode)
            end.append(m["end_L"])
            mean.append(m["mean_L"])
        out[f"{name}/end_L"] = round(float(np.mean(end)), 4)
        out[f"{name}/mean_L"] = round(float(np.mean(mean)), 4)
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--preset", default="cpu-demo")
    parser.add_argument("--collect", default="still,noise0.3")
    parser.add_argument("--episodes", type=int, default=150)
    parser.add_argument("--updates", default="500,1000,2000")
    parser.add_argument("--eval-episodes", type=int, default=12, help="per target")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-seed", type=int, default=31337)
    parser.add_argument("--lr", type=float, default=None, help="the predictor's learning rate (default: the preset's)")
    parser.add_argument("--shift", type=int, default=None, help="the predictor's augment_shift (default: the preset's)")
    parser.add_argument("--torso", default=None, help="the predictor's torso channels, e.g. 16,32,32 (default: the preset's)")
    parser.add_argument("--mlp", default=None, help="the predictor's MLP widths, e.g. 256 (default: the preset's)")
    parser.add_argument("--weight-decay", type=float, default=0.0, help="AdamW's decoupled weight decay on the predictor (0: the learner's Adam)")
    parser.add_argument("--targets", default=None, help="comma-separated target sensors (default: the preset's)")
    parser.add_argument("--n-step", type=int, default=None, help="the window's n (default: the preset's agent.n_step)")
    parser.add_argument(
        "--episode-seconds", type=float, default=None, help="length of the collected episodes (default: the preset's); held-out episodes keep the preset's"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = PRESETS[args.preset]
    widths = {k: tuple(int(c) for c in v.split(",")) for k, v in (("torso_channels", args.torso), ("mlp", args.mlp)) if v}
    pred = {k: v for k, v in (("learning_rate", args.lr), ("augment_shift", args.shift)) if v is not None} | widths
    cfg = dataclasses.replace(cfg, predictor=dataclasses.replace(cfg.predictor, **pred))
    if args.targets:
        cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, target_sensors=tuple(args.targets.split(","))))
    if args.n_step is not None:
        cfg = dataclasses.replace(cfg, agent=dataclasses.replace(cfg.agent, n_step=args.n_step))
    counts = sorted(int(u) for u in args.updates.split(","))
    for collect in args.collect.split(","):
        t0 = time.time()
        torch.manual_seed(args.seed)
        env = LookAtEnv(cfg.env)  # held-out scoring: the preset's episodes
        collect_env = env if args.episode_seconds is None else LookAtEnv(dataclasses.replace(cfg.env, episode_seconds=args.episode_seconds))
        learner = Learner(cfg, env.task.sensors.bounds)
        if args.weight_decay:
            learner.predictor_opt = torch.optim.AdamW(learner.predictor.parameters(), lr=cfg.predictor.learning_rate, weight_decay=args.weight_decay)
        S = len(cfg.env.target_sensors)
        steps = collect_env.config.steps_per_episode
        replay = Replay(args.episodes * (steps + 1), env.observation_space["image"].shape, S, cfg.agent.n_step, seed=args.seed)
        actor, explore = _actor(learner, S, collect, args.seed)
        collect_env.reset(seed=args.seed)
        for _ in range(args.episodes):
            replay.add_episode(run_episode(collect_env, actor, explore=explore)[0])
        done, replay_L = 0, []
        for count in counts:
            t_fit = time.time()
            while done < count:
                m = learner.predictor_step(replay.sample(cfg.replay.batch_size))
                replay_L.append(m.get(f"predictor_L/{cfg.env.target_sensors[0]}", float("nan")))
                done += 1
            fit_s = time.time() - t_fit
            row = {"collect": collect, "lr": cfg.predictor.learning_rate, "shift": cfg.predictor.augment_shift, "n_step": cfg.agent.n_step, "targets": cfg.env.target_sensors, "torso": cfg.predictor.torso_channels, "mlp": cfg.predictor.mlp, "weight_decay": args.weight_decay, "episodes": args.episodes, "episode_steps": steps, "updates": count, "replay_L_last200": round(float(np.mean(replay_L[-200:])), 4)}
            for kind, (a, ex) in {"still": _actor(learner, S, "still", 0), "own": (actor, explore)}.items():
                for key, value in _score(learner, env, a, ex, args.eval_episodes, args.eval_seed).items():
                    row[f"{kind}/{key}"] = value
            row["seconds"] = round(time.time() - t0)
            row["fit_s_since_last"] = round(fit_s, 1)
            print(json.dumps(row), flush=True)
        env.close()
        if collect_env is not env:
            collect_env.close()


if __name__ == "__main__":
    main()
