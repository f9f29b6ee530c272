"""Probe: is the policy's gradient signal or noise at a run's milestones? Adam rescales every
step to about the learning rate, so where the batch's deterministic policy gradient (DPG) is
mostly noise, the policy random-walks instead of climbing the critic. One JSON line per
(milestone, target):

    python scripts/probe_policy_gradient.py RUN --milestones 30000,40020,50040 --batches 40

For each milestone the run's agent at that point is loaded; transitions are drawn from the
run's latest checkpoint's replay (so every milestone is probed on the same late data), and
each transition's DPG gradient of -Q(x, pi(x)) with respect to the policy's parameters is taken
for every wrist target's one-hot (the preact penalty left out: it is not the critic's signal).
From the per-transition gradients g_s (mean g, per-transition covariance trace tr S) it
reports (both unbiased) the gradient noise scale B_noise = tr S / |g|^2 (McCandlish et al. 2018: the batch size
at which a batch's noise equals its signal) and the signal-to-noise of one batch of the run's
size, |g|^2 / (tr S / B). A batch SNR well below 1 means each update moves the policy mostly
at random; the action gradient's size |dQ/da| is given beside.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from looking.analysis.episodes import load_run
from looking.losses import categorical_mean
from looking.replay import Replay
from looking.training.checkpoint import latest_checkpoint, load_replay


def _features_and_onehot(learner: object, x_t: torch.Tensor, target: int, num_targets: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The critic torso's features of ``x_t`` (no gradient) and one target's one-hot rows."""
    with torch.no_grad():
        features = learner.agent.torso(x_t)
    onehot = torch.zeros(len(features), num_targets)
    onehot[:, target] = 1.0
    return features, onehot


def _flat(grads: tuple[torch.Tensor, ...]) -> np.ndarray:
    return torch.cat([g.reshape(-1) for g in grads]).numpy()


def _per_transition_grads(learner: object, x_t: torch.Tensor, target: int, num_targets: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """[B, P] flattened policy-parameter DPG gradients, [B] |dQ/da| and the [B, 4] actions, for one target's one-hot."""
    agent = learner.agent
    params = list(agent.policy.parameters())
    features, onehot = _features_and_onehot(learner, x_t, target, num_targets)
    with torch.no_grad():
        actions = torch.tanh(agent.policy.preactivation(features, onehot)).numpy()
    grads, action_grads = [], []
    for i in range(len(features)):
        f, h = features[i : i + 1], onehot[i : i + 1]
        action = torch.tanh(agent.policy.preactivation(f, h))
        a_leaf = action.detach().requires_grad_(True)
        q_leaf = categorical_mean(agent.critic(f, h, a_leaf), learner.critic_atoms).sum()
        action_grads.append(float(torch.autograd.grad(q_leaf, a_leaf)[0].norm()))
        q = categorical_mean(agent.critic(f, h, action), learner.critic_atoms).sum()
        grads.append(_flat(torch.autograd.grad(-q, params)))
    return np.stack(grads), np.asarray(action_grads), actions


def _penalty_grad(learner: object, x_t: torch.Tensor, target: int, num_targets: int, weight: float) -> np.ndarray:
    """The preact penalty's mean gradient over the transitions, flattened like the DPG's."""
    features, onehot = _features_and_onehot(learner, x_t, target, num_targets)
    loss = weight * learner.agent.policy.preactivation(features, onehot).square().mean()
    return _flat(torch.autograd.grad(loss, list(learner.agent.policy.parameters())))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--milestones", default="30000,40020,50040", help="comma-separated env steps of the run's milestones")
    parser.add_argument(
        "--batches", type=int, default=40, help="batches of the run's size drawn per milestone (the same for every milestone)"
    )
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    latest = latest_checkpoint(args.run_dir)
    if latest is None:
        raise SystemExit(f"{args.run_dir} has no checkpoint with a replay")
    x_t = None  # the same transitions for every milestone, drawn once
    for steps in (int(s) for s in args.milestones.split(",")):
        milestone = args.run_dir / "milestones" / f"step_{steps:010d}"
        cfg, learner, state, _, env = load_run(args.run_dir, checkpoint=milestone)
        env.close()
        if x_t is None:
            replay = Replay(
                cfg.replay.capacity, env.observation_space["image"].shape, len(cfg.env.target_sensors), cfg.agent.n_step, seed=args.seed
            )
            load_replay(replay, latest / "replay.npz")
            # draws from --seed, not from where the run's sampler stopped
            replay.restore_sampling_state({"rng": np.random.default_rng(args.seed).bit_generator.state, "sampled": 0})
            batches = [replay.sample(cfg.replay.batch_size, counted=False) for _ in range(args.batches)]
            x_t = torch.cat([learner._pairs(learner._window(b)[0])[:, 0] for b in batches])
        names = cfg.env.target_sensors
        for k, name in enumerate(names):
            g, dq_da, actions = _per_transition_grads(learner, x_t, k, len(names))
            # unbiased: the sample covariance's trace (ddof 1), and |mean|^2 less its noise tr S / N
            mean = g.mean(axis=0)
            trace = float(((g - mean) ** 2).sum() / (len(g) - 1))
            signal = float(mean @ mean) - trace / len(g)
            row = {
                "run": str(args.run_dir),
                "env_steps": int(state["env_steps"]),
                "target": name,
                "transitions": len(g),
                "signal_sq": signal,
                "noise_trace": trace,
                "noise_scale_B": trace / signal if signal > 0 else None,
                "batch_snr": signal / (trace / cfg.replay.batch_size),
                "batch_size": cfg.replay.batch_size,
                "mean_abs_dQ_da": float(dq_da.mean()),
            }
            # where the policy acts: its mean action and the share of saturated components
            # (|a| > 0.95, where tanh's slope is below a tenth and the preact penalty pulls back)
            row["mean_action"] = [round(float(v), 3) for v in actions.mean(axis=0)]
            row["saturated_share"] = [round(float(v), 3) for v in (np.abs(actions) > 0.95).mean(axis=0)]
            # the penalty's pull on the policy against the DPG push (cosine of the two mean gradients)
            penalty = _penalty_grad(learner, x_t, k, len(names), cfg.agent.preact_penalty)
            row["penalty_norm"] = float(np.linalg.norm(penalty))
            row["dpg_norm"] = float(np.linalg.norm(mean))
            row["cos_dpg_penalty"] = float(mean @ penalty / max(np.linalg.norm(mean) * np.linalg.norm(penalty), 1e-30))
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
