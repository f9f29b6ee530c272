"""Calibration against the paper's Blind row: the TD fixed point of a predictor that sees nothing.

A Blind predictor (paper 4.2.1) can only learn each sensor's prior: one return distribution
Z for every input. Under the distributional TD loss its fixed point is the Z that equals the
mean of its own projected targets, Z = E_t[proj(s_{t+1} + gamma_pred Z)], and its error is
L = E_t[CE(proj(s_{t+1} + gamma_pred Z), Z)] (the paper's unit) or the KL (L minus the
targets' entropy). Both follow from the hand's sensor sequences alone, with no network and
no rendering, so the calibration takes seconds per sensor and has no training noise:
``looking calibrate`` prints them beside the paper's Blind (c) row.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from looking.config import PAPER_TARGETS, EnvConfig, PredictorConfig
from looking.env.task import LookAtTask
from looking.evaluation.metrics import EDGE_STEPS
from looking.losses import categorical_l2_project, entropy, sensor_supports

#: The paper's Table 1, Blind (c): end-of-episode L per target (10 seeds, ±1.96σ omitted).
PAPER_BLIND_C: dict[str, float] = {
    "little_finger_touch": 0.680,
    "forefinger_root": 4.12,
    "thumb_root": 4.11,
    "wrist_flexion": 3.84,
    "wrist_deviation": 4.08,
}


def sensor_sequences(env: EnvConfig, episodes: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """Readings of ``env.target_sensors`` along ``episodes`` episodes with a still camera.

    Returns ([E, T + 1, S] readings, [S, 2] bounds, each sensor's kind); physics only,
    nothing is rendered.
    """
    task = LookAtTask(env)
    rng = np.random.default_rng(seed)
    steps = env.steps_per_episode
    out = np.zeros((episodes, steps + 1, len(env.target_sensors)))
    still = np.zeros(4)
    for e in range(episodes):
        task.reset(rng)
        out[e, 0] = task.sensor_values()
        for t in range(steps):
            task.step(still)
            out[e, t + 1] = task.sensor_values()
    bounds = task.sensors.bounds.copy()
    kinds = tuple(spec.kind for spec in task.sensors.specs)
    task.close()
    return out, bounds, kinds


def _targets(s_next: torch.Tensor, atoms: torch.Tensor, probs: torch.Tensor, gamma_pred: float, chunk: int = 4096) -> torch.Tensor:
    """proj(s + gamma_pred Z) for every reading s [N], Z = (atoms [K], probs [K]): [N, K]."""
    parts = []
    for i in range(0, len(s_next), chunk):
        s = s_next[i : i + chunk]
        z = s[:, None] + gamma_pred * atoms[None, :]
        parts.append(categorical_l2_project(z, probs.expand(len(s), -1), atoms))
    return torch.cat(parts)


def blind_fixed_point(readings: np.ndarray, bounds: np.ndarray, gamma_pred: float, num_atoms: int, iterations: int = 100) -> dict[str, Any]:
    """The Blind predictor's fixed point for each sensor of ``readings`` [E, T + 1, S].

    Returns per sensor: ``end_L`` and ``end_KL`` (over each episode's last EDGE_STEPS
    predictions, as Table 1's ``end_L``), ``mean_L`` / ``mean_KL`` over every step, the
    prior's entropy, and the fraction of non-zero readings (for touch sensors).
    """
    sup = sensor_supports(torch.as_tensor(bounds, dtype=torch.float64), gamma_pred, num_atoms)
    e, t1, s_count = readings.shape
    out: dict[str, Any] = {}
    for i in range(s_count):
        atoms = sup[i]
        s_next = torch.as_tensor(readings[:, 1:, i], dtype=torch.float64)  # prediction at x_j uses s_{j+1}
        flat = s_next.reshape(-1)
        probs = torch.full((num_atoms,), 1.0 / num_atoms, dtype=torch.float64)
        for _ in range(iterations):
            new = _targets(flat, atoms, probs, gamma_pred).mean(dim=0)
            # The map contracts by gamma_pred per iteration (0.25 by default): 1e-9 in about 15.
            done = float((new - probs).abs().max()) < 1e-9
            probs = new
            if done:
                break
        targets = _targets(flat, atoms, probs, gamma_pred).view(e, t1 - 1, num_atoms)
        log_p = torch.log(probs.clamp_min(1e-300))
        ce = -(targets * log_p).sum(dim=-1)  # [E, T]
        kl = ce - entropy(targets)
        end = slice(t1 - 1 - EDGE_STEPS, t1 - 1)
        out[i] = {
            "end_L": float(ce[:, end].mean()),
            "end_KL": float(kl[:, end].mean()),
            "mean_L": float(ce.mean()),
            "mean_KL": float(kl.mean()),
            "prior_entropy": float(entropy(probs)),
            "nonzero_fraction": float((flat > 1e-6).double().mean()),
        }
    return out


def calibrate_blind(
    env: EnvConfig | None = None, episodes: int = 100, seed: int = 0, predictor: PredictorConfig | None = None
) -> dict[str, Any]:
    """Blind fixed points of ``env``'s targets (default: the paper's five) beside the paper's Blind (c) row."""
    env = env or EnvConfig(target_sensors=PAPER_TARGETS)
    predictor = predictor or PredictorConfig()
    gamma_pred = predictor.gamma_pred(env.control_dt)
    readings, bounds, kinds = sensor_sequences(env, episodes, seed)
    fixed = blind_fixed_point(readings, bounds, gamma_pred, predictor.num_atoms)
    rows = {}
    for i, name in enumerate(env.target_sensors):
        row = {"kind": kinds[i], **fixed[i]}
        paper = PAPER_BLIND_C.get(name)
        row["paper_end_L"] = paper
        row["ratio_to_paper"] = row["end_L"] / paper if paper else None
        rows[name] = row
    return {"episodes": episodes, "seed": seed, "gamma_pred": gamma_pred, "num_atoms": predictor.num_atoms, "sensors": rows}


def calibration_markdown(result: dict[str, Any]) -> str:
    """The calibration as a Markdown table (ours beside the paper's, both in nats)."""
    lines = [
        "| target | ours: end L (nats) | paper Blind (c) | ours / paper | ours: end KL | non-zero readings |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in result["sensors"].items():
        paper = f"{r['paper_end_L']:.3g}" if r["paper_end_L"] else "-"
        ratio = f"{r['ratio_to_paper']:.2f}" if r["ratio_to_paper"] else "-"
        nonzero = f"{r['nonzero_fraction']:.1%}" if r["kind"] == "touch" else "-"
        lines.append(f"| {name} | {r['end_L']:.3f} | {paper} | {ratio} | {r['end_KL']:.3f} | {nonzero} |")
    return "\n".join(lines) + "\n"
