"""Evaluation rollouts: per target sensor, the prediction error L along episodes.

For each episode the record holds the paper's quantities: ``end_L`` (Table 1),
``improvement`` (figure 4a), ``mean_L`` (figure 4b), plus what the figures need: the
target's image location at the episode's end per scale, and the camera's trajectory.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from looking.config import RunConfig
from looking.env.gym import LookAtEnv
from looking.errors import ConfigError, NoWeightAverage
from looking.evaluation.methods import method_of
from looking.evaluation.metrics import EPISODE_METRICS, episode_metrics, hand_digest, own_motion
from looking.learner import Learner
from looking.machine import resolve_device
from looking.training.actor import Actor, run_episode
from looking.training.checkpoint import first_readable, load_run_config, load_state


def evaluate_policy(
    learner: Learner,
    env: LookAtEnv,
    actor: Actor,
    episodes_per_target: int,
    seed: int,
    targets: tuple[str, ...] | None = None,
    progress: bool = False,
    hide_occluder: bool = False,
) -> dict[str, Any]:
    """Run ``episodes_per_target`` noise-free episodes for every target sensor (or for each
    of ``targets``, in the config's order: policies evaluated with the same ``targets`` are
    paired as well).

    Returns ``{"per_target": {name: {"end_L": [...], "improvement": [...], "mean_L": [...],
    ... (every :data:`~looking.evaluation.metrics.EPISODE_METRICS`, L in the paper's cross-entropy unit
    and the same with ``_KL``), "end_uv": [...], "end_visible": [...], "end_camera_pos":
    [...], "end_pose": [...], "visible": [...], "occluded": [...], "trajectories": [...], "hand_digest": [...],
    "uv_track": [...], "own_motion": [...]}},
    "summary": {name: {metric: mean}}}``; ``visible`` is, per episode, whether the target is
    inside the widest scale at each step (0/1, steps 0 to T), for the finding-the-hand
    analysis, ``end_pose`` the camera bot's joints (azimuth, elevation, distance, yaw) at the
    episode's end (a still pose that reproduces its end view: the Oracle's agent-view pose,
    :func:`~looking.evaluation.baselines.agent_end_poses`), and ``occluded`` whether the occluding board crosses the line of sight to it
    (0 throughout without a board); ``uv_track`` the target's widest-scale image position at
    every step and ``own_motion`` its own image motion per step (for
    :mod:`looking.analysis.tracking`; :func:`~looking.evaluation.metrics.own_motion`). Episode k of
    every target starts from the same environment state for any policy given the same
    ``seed`` (the policy's own randomness has its own generator), so two policies'
    results are paired episode by episode. ``progress``: a bar over the episodes (it draws
    on no generator, so the results are the same with it). ``hide_occluder``: every
    episode's board is drawn and then moved away, so the episodes are the same ones without
    it (figure 9's control, paired with an evaluation under the same seed).
    """
    env.reset(seed=seed)
    per_target: dict[str, dict[str, list]] = {}
    chosen = [name for name in env.config.target_sensors if targets is None or name in targets]
    bar = tqdm(total=len(chosen) * episodes_per_target, desc="evaluate", unit="episode", disable=not progress)
    for index, name in enumerate(env.config.target_sensors):
        if name not in chosen:
            continue
        rec = _empty_record()
        bar.set_postfix_str(name)
        for _ in range(episodes_per_target):
            options = {"target_index": index, "hide_occluder": hide_occluder}
            episode, traj = run_episode(env, actor, explore=False, version=learner.updates, options=options)
            m = episode_metrics(learner, episode)
            for key in EPISODE_METRICS:
                rec[key].append(m[key])
            rec["end_uv"].append(np.asarray(traj.target_uv[-1]).tolist())
            rec["end_visible"].append(np.asarray(traj.target_visible[-1]).tolist())
            rec["end_camera_pos"].append(np.asarray(traj.camera_pos[-1]).tolist())
            rec["end_pose"].append(np.asarray(traj.cambot_qpos[-1], float).round(6).tolist())
            rec["visible"].append([int(v[0]) for v in traj.target_visible])
            rec["occluded"].append([int(o) for o in traj.target_occluded])
            rec["trajectories"].append(np.asarray(traj.camera_pos).round(4).tolist())
            rec["hand_digest"].append(hand_digest(episode.sensors))
            uv = np.array([u[0] for u in traj.target_uv], float)
            own = own_motion(env.task.geometry, np.array(traj.camera_pos), np.array(traj.camera_xmat), np.array(traj.target_pos), uv)
            rec["uv_track"].append(uv.round(4).tolist())
            rec["own_motion"].append(own.round(4).tolist())
            bar.update()
        per_target[name] = rec
    bar.close()
    summary = {name: {key: float(np.mean(rec[key])) for key in EPISODE_METRICS} for name, rec in per_target.items()}
    return {"per_target": per_target, "summary": summary}


def _empty_record() -> dict[str, list]:
    return {k: [] for k in (*EPISODE_METRICS, "end_uv", "end_visible", "end_camera_pos", "end_pose", "visible", "occluded", "trajectories", "hand_digest", "uv_track", "own_motion")}


def evaluate_policy_vector(learner: Learner, env: Any, actor: Any, seed: int) -> dict[str, Any]:
    """:func:`evaluate_policy` on a lockstep vector environment (the warp backend): its W
    worlds play W episodes of one target at once, each target from ``reset(seed=seed +
    index)``, so any two policies evaluated with the same seed see the same episodes.
    Returns the same structure as :func:`evaluate_policy` (W episodes per target)."""
    from looking.training.actor import run_vector_episodes

    per_target: dict[str, dict[str, list]] = {}
    for index, name in enumerate(env.config.target_sensors):
        rec = _empty_record()
        batch = run_vector_episodes(env, actor, explore=False, options={"target_index": index}, seed=seed + index, record_info=True)
        host = {k: v.cpu().numpy() for k, v in batch.infos.items()}
        for world in range(batch.actions.shape[0]):
            episode = batch.episode(world, learner.updates)
            m = episode_metrics(learner, episode)
            for key in EPISODE_METRICS:
                rec[key].append(m[key])
            rec["end_uv"].append(host["target_uv"][world, -1].tolist())
            rec["end_visible"].append(host["target_visible"][world, -1].tolist())
            rec["end_camera_pos"].append(host["camera_pos"][world, -1].tolist())
            rec["end_pose"].append(host["cambot_qpos"][world, -1].astype(float).round(6).tolist())
            rec["visible"].append(host["target_visible"][world, :, 0].astype(int).tolist())
            rec["trajectories"].append(host["camera_pos"][world].round(4).tolist())
            rec["hand_digest"].append(hand_digest(episode.sensors))
            uv = host["target_uv"][world, :, 0].astype(float)
            own = own_motion(env.geometry, host["camera_pos"][world], host["camera_xmat"][world], host["target_pos"][world], uv)
            rec["uv_track"].append(uv.round(4).tolist())
            rec["own_motion"].append(own.round(4).tolist())
        del rec["occluded"]  # the warp backend does not test the board: an analysis needing it says so
        per_target[name] = rec
    summary = {name: {key: float(np.mean(rec[key])) for key in EPISODE_METRICS} for name, rec in per_target.items()}
    return {"per_target": per_target, "summary": summary}


def evaluation_policy(cfg: RunConfig) -> str:
    """The policy a run is judged by: ``ema``, the average of its agent's weights, where it keeps
    one (``AgentConfig.eval_ema_rate``), else ``agent``, its policy's own weights. Every command
    that evaluates a run defaults to it."""
    return "ema" if cfg.agent.eval_ema_rate is not None else "agent"


def acting_net(learner: Learner, policy: str) -> tuple[Any, str]:
    """The network and the actor's policy that evaluating ``policy`` means: ``ema`` is the
    run's weight average (``AgentConfig.eval_ema_rate``) acting as ``agent``; ``swapped`` is the
    run's evaluation policy (:func:`evaluation_policy`) told another target; every other policy
    acts with the learner's own agent. Raises ``NoWeightAverage`` (a ``ValueError``) for a run
    that keeps none."""
    if policy == "swapped":
        return (learner.agent if learner.agent_ema is None else learner.agent_ema), policy
    if policy != "ema":
        return learner.agent, policy
    if learner.agent_ema is None:
        raise NoWeightAverage(
            "policy 'ema': this run keeps no average of its agent's weights; train with --agent.eval-ema-rate RATE "
            "(e.g. 4e-4) to keep one"
        )
    return learner.agent_ema, "agent"


def evaluate_learner(
    cfg: Any,
    learner: Learner,
    policy: str,
    episodes_per_target: int,
    seed: int,
    env: LookAtEnv | None = None,
    targets: tuple[str, ...] | None = None,
    progress: bool = False,
    hide_occluder: bool = False,
) -> dict[str, Any]:
    """:func:`evaluate_policy` of ``learner`` (its predictor, and its policy, its weight
    average ``ema``, its policy told the wrong target ``swapped``, or ``random`` /
    ``zero``) on the backend ``cfg`` trained on: a warp run is evaluated on the warp
    backend (``episodes_per_target`` worlds at once on the learner's device, through
    :func:`evaluate_policy_vector`), so its predictor sees the images it learned from.
    ``env``: a CPU environment of ``cfg.env`` to use (and close) instead of building one.
    ``targets``: evaluate only these targets (the CPU backend; default all). ``progress``: a
    bar over the CPU backend's episodes. ``hide_occluder``: the same episodes with each
    board moved away (the CPU backend, a run trained with ``EnvConfig.occluder``)."""
    import torch

    unknown = set(targets or ()) - set(cfg.env.target_sensors)
    if unknown:
        raise ConfigError(f"targets {sorted(unknown)} are not the run's; allowed {', '.join(cfg.env.target_sensors)}")
    if targets is not None and cfg.backend == "warp":
        raise ConfigError("evaluating a subset of targets is not implemented for the warp backend")
    if hide_occluder and not cfg.env.occluder:
        raise ConfigError("hide_occluder: this run's environment has no occluding board (EnvConfig.occluder is off)")
    if hide_occluder and cfg.backend == "warp":
        raise ConfigError("hide_occluder is not implemented for the warp backend")

    net, acting = acting_net(learner, policy)
    with torch.no_grad():
        if cfg.backend == "warp":
            from looking.env.vector import make_vec_env
            from looking.training.actor import BatchedActor

            if env is not None:
                env.close()
            env = make_vec_env(cfg.env, episodes_per_target, backend="warp", device=str(learner.device))
            generator = torch.Generator(device=learner.device).manual_seed(seed)
            result = evaluate_policy_vector(learner, env, BatchedActor(net, 0.0, generator, policy=acting), seed)
        else:
            env = env or LookAtEnv(cfg.env)
            actor = Actor(net, len(cfg.env.target_sensors), 0.0, np.random.default_rng(seed), policy=acting)
            result = evaluate_policy(learner, env, actor, episodes_per_target, seed, targets, progress=progress, hide_occluder=hide_occluder)
    env.close()
    return result


def evaluate_run(
    run_dir: str,
    episodes_per_target: int = 5,
    policy: str | None = None,
    seed: int = 10_000,
    checkpoint: Path | None = None,
    targets: tuple[str, ...] | None = None,
    progress: bool = False,
    hide_occluder: bool = False,
) -> dict[str, Any]:
    """Evaluate a run's latest checkpoint (or ``checkpoint``: a milestone) with
    :func:`evaluate_learner`: its predictor, with its policy (no exploration noise; None: the
    run's evaluation policy, :func:`evaluation_policy`) or with a ``random`` / ``zero`` camera
    policy; ``targets``: only these; ``progress``: a bar over the episodes; ``hide_occluder``:
    each episode's board moved away (recorded in the result). The result names the policy."""
    from looking.config import config_to_dict

    saved = load_run_config(Path(run_dir))
    policy = policy or evaluation_policy(saved)
    device = resolve_device(saved.device) if saved.backend == "warp" else torch.device("cpu")
    cfg, learner, state, checkpoint, env = load_run(run_dir, device=device, checkpoint=checkpoint)
    result = evaluate_learner(
        cfg, learner, policy, episodes_per_target, seed, env=env, targets=targets, progress=progress, hide_occluder=hide_occluder
    )
    result.update(
        method=method_of(cfg),
        camera=cfg.env.camera.kind,
        seed=cfg.seed,
        preset=cfg.preset,
        config=config_to_dict(cfg),
        run_dir=str(run_dir),
        checkpoint=checkpoint.name,
        env_steps=int(state["env_steps"]),
        wall_s=float(state["wall_s"]),
        updates=int(state["learner"]["updates"]),
        policy=policy,
        hide_occluder=hide_occluder,
    )
    return result


def milestone_at(run_dir: str | Path, env_steps: int) -> Path:
    """The run's first milestone at or after ``env_steps`` env steps (milestones land on the
    first episode end past each multiple of ``milestone_every_steps``, so 20,000 finds
    ``step_0000020040``). Raises ``ValueError`` naming the milestones there are."""
    from looking.training.checkpoint import milestones

    kept = milestones(Path(run_dir))
    later = [p for p in kept if int(p.name.removeprefix("step_")) >= env_steps]
    if not later:
        have = ", ".join(str(int(p.name.removeprefix("step_"))) for p in kept) or "none (train with --milestone-every-steps N)"
        raise ConfigError(f"{run_dir} has no milestone at or after {env_steps} env steps; its milestones: {have}")
    return later[0]


def write_evaluation(
    run_dir: str | Path,
    episodes_per_target: int,
    policy: str | None,
    seed: int,
    out: Path | None = None,
    checkpoint: Path | None = None,
    progress: bool = False,
    hide_occluder: bool = False,
    targets: tuple[str, ...] | None = None,
) -> tuple[Path, dict[str, Any]]:
    """:func:`evaluate_run` written atomically to ``out`` (default ``RUN_DIR/eval/POLICY.json``
    with POLICY the one evaluated: None is the run's evaluation policy,
    where ``looking report`` and ``looking experiment demo`` look; for a ``checkpoint`` other
    than the latest, ``RUN_DIR/eval/POLICY-CHECKPOINT.json``; with ``hide_occluder`` the
    name gains ``-hidden``, with ``targets`` ``-NAME+NAME``); returns (path, result)."""
    from looking.training.checkpoint import write_atomic_text

    result = evaluate_run(
        str(run_dir), episodes_per_target, policy, seed, checkpoint=checkpoint, targets=targets, progress=progress, hide_occluder=hide_occluder
    )
    name = (
        result["policy"]
        + ("" if checkpoint is None else f"-{Path(checkpoint).name}")
        + ("-hidden" if hide_occluder else "")
        + ("" if not targets else "-" + "+".join(targets))
        + ".json"
    )
    path = Path(out) if out is not None else Path(run_dir) / "eval" / name
    write_atomic_text(path, json.dumps(result))
    return path, result


def load_run(
    run_dir: str | Path, device: str | torch.device = "cpu", checkpoint: Path | None = None
) -> tuple[RunConfig, Learner, dict[str, Any], Path, LookAtEnv]:
    """A run's config, a learner on ``device`` holding its latest checkpoint (or
    ``checkpoint``, e.g. a milestone), that state and checkpoint, and an environment of the
    run's config (the caller closes it)."""
    run = Path(run_dir)
    cfg = load_run_config(run)
    if checkpoint is None:
        checkpoint, state = first_readable(run)  # the newest readable one, with a warning for each skipped
    else:
        state = load_state(checkpoint)
    env = LookAtEnv(cfg.env)
    learner = Learner(cfg, env.task.sensors.bounds, device=device)
    learner.load_state_dict(state["learner"])
    return cfg, learner, state, checkpoint, env
