"""A tiny pixel-observation control problem that the D4PG unit must solve.

A point s in [-1, 1] is drawn into a 4x4 image (its value as the red channel). The
one-hot target picks a goal, -0.6 or +0.6; action[0] moves the point by 0.25 * a per
step and the reward is -|s' - goal|. Episodes last 15 steps and start anywhere. A
random policy ends about 0.6 away from the goal; a solved one within 0.1.

``looking bench nstep`` runs it for several n-step values (the measurement behind
``AgentConfig.n_step``'s default), and a slow test checks that D4PG solves it.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch

from looking.d4pg import D4PG
from looking.losses import uniform_support
from looking.nets.heads import Agent
from looking.nets.impala import frames_to_input

GOALS = np.array([-0.6, 0.6])
STEPS = 15


def _image(s: float) -> np.ndarray:
    img = np.zeros((1, 4, 4, 3), dtype=np.uint8)
    img[..., 0] = np.uint8(round((s + 1.0) / 2.0 * 255))
    return img


def _x(prev: np.ndarray, cur: np.ndarray) -> torch.Tensor:
    return frames_to_input(torch.from_numpy(np.stack([prev, cur], axis=-5)), channels_last=False)


def run_toy(n_step: int = 1, updates: int = 2000, seed: int = 0, batch_size: int = 64) -> dict[str, Any]:
    """Train D4PG on the toy for ``updates`` updates; returns the greedy policy's final error.

    Returns a dict with ``final_error`` (mean |s_T - goal| of 40 greedy episodes),
    ``random_error`` (the same for uniform random actions) and the error after every
    quarter of training (``curve``).
    """
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    gamma = 0.9
    agent = Agent(
        in_channels=6, resolution=4, num_targets=2, num_atoms=51, torso_channels=(8,), policy_hidden=(64, 64), critic_hidden=(64, 64)
    )
    atoms = uniform_support(-2.0 / (1 - gamma), 0.0, 51)
    d4pg = D4PG(agent, atoms, lr_policy=1e-3, lr_critic=1e-3, tau=0.01, grad_clip=40.0, preact_penalty=1e-3)
    # replay of whole episodes: states [E, T+1], actions [E, T], goals [E]
    states, actions, goals = [], [], []

    def episode(policy: str, goal: int | None = None, sigma: float = 0.3) -> tuple[np.ndarray, np.ndarray, int]:
        g = int(rng.integers(2)) if goal is None else goal
        s = np.empty(STEPS + 1)
        a = np.zeros((STEPS, 4))
        s[0] = rng.uniform(-1, 1)
        onehot = torch.eye(2)[g : g + 1]
        for t in range(STEPS):
            if policy == "random":
                a[t, 0] = rng.uniform(-1, 1)
            else:
                with torch.no_grad():
                    x = _x(_image(s[max(t - 1, 0)])[None], _image(s[t])[None])
                    a[t] = agent.act(x, onehot)[0].numpy()
                if policy == "explore":
                    a[t] = np.clip(a[t] + rng.normal(0, sigma, 4), -1, 1)
            s[t + 1] = np.clip(s[t] + 0.25 * a[t, 0], -1, 1)
        return s, a, g

    def evaluate(policy: str) -> float:
        return float(np.mean([abs(episode(policy, goal=g)[0][-1] - GOALS[g]) for g in [0, 1] * 20]))

    def store(s: np.ndarray, a: np.ndarray, g: int) -> None:
        states.append(s)
        actions.append(a)
        goals.append(g)

    curve = []
    t0 = time.perf_counter()
    for _ in range(20):
        store(*episode("random"))
    for u in range(updates):
        if u % 20 == 0:
            store(*episode("explore"))
        e = rng.integers(len(states), size=batch_size)
        t = rng.integers(STEPS - n_step + 1, size=batch_size)
        # gather only the sampled episodes (not the whole growing list) each update
        S, A, G = np.stack([states[i] for i in e]), np.stack([actions[i] for i in e]), np.array([goals[i] for i in e])
        rows = np.arange(batch_size)
        frame = np.stack([_image(v) for v in S.reshape(-1)]).reshape(batch_size, STEPS + 1, 1, 4, 4, 3)
        x_t = _x(frame[rows, np.maximum(t - 1, 0)], frame[rows, t])
        x_tn = _x(frame[rows, t + n_step - 1], frame[rows, t + n_step])
        rewards = -np.abs(S[rows[:, None], t[:, None] + 1 + np.arange(n_step)] - GOALS[G][:, None])
        ret = torch.as_tensor((rewards * gamma ** np.arange(n_step)).sum(1), dtype=torch.float32)
        onehot = torch.eye(2)[G]
        critic_loss, policy_loss, _ = d4pg.losses(
            x_t,
            x_tn,
            onehot,
            torch.as_tensor(A[rows, t], dtype=torch.float32),
            ret,
            torch.full((batch_size,), gamma**n_step),
        )
        d4pg.apply(critic_loss, policy_loss)
        if (u + 1) % max(1, updates // 4) == 0:
            curve.append(evaluate("greedy"))
    return {
        "n_step": n_step,
        "updates": updates,
        "final_error": evaluate("greedy"),
        "random_error": evaluate("random"),
        "curve": curve,
        "seconds": time.perf_counter() - t0,
    }
