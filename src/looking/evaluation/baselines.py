"""The baselines of Table 1 (paper 4.2.1), each for the conventional and the foveal camera.

* ``blind``: a predictor trained on a camera pointed away from the hand; it can only learn
  each sensor's prior (an upper bound on the error).
* ``random``: the full training run with the policy's and critic's learning rates at zero;
  the camera spawns at random and, under the untrained policy, hardly moves.
* ``geometric``: ``random`` with the yaw servoed to point the camera at the hand every step
  (``EnvConfig.yaw_control = "look_at_hand"``); only the position is random.
* ``oracle``: for each of several hand-chosen fixed poses around and facing the hand, a
  predictor of its own; per sensor, the minimum error over poses (a lower bound). In
  ``looking experiment table1`` the poses also include Ours' typical end view per target
  (:func:`agent_end_poses`; the sweep alone missed the best wrist-flexion view at
  ``cpu-paper`` scale, docs/notebook/table1-2026-12-23.md).
* ``ours``: the method itself, the preset's training run.

Every method writes ``OUT/eval/agent.json`` in the format of ``looking evaluate`` with
``method``, ``camera`` and ``seed`` added, so ``looking report`` treats all rows alike.
Budgets follow the preset: a predictor-only baseline sees ``total_env_steps`` of experience
per pose and takes as many predictor updates as the training run would.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from looking.config import CAMBOT_RANGES, RunConfig, config_to_dict
from looking.errors import ConfigError, InputError, RunExists
from looking.evaluation.methods import METHODS, TRAINED_METHODS, method_config
from looking.training.checkpoint import latest_checkpoint, write_atomic_text

log = logging.getLogger(__name__)

#: A job of training seed K is evaluated on environment seed K + EVAL_SEED_OFFSET: held out
#: from training, and the same for every method of that seed (paired episodes).
EVAL_SEED_OFFSET = 10_000

#: The Blind camera: high above and behind the hand, yawed half a turn to face away.
BLIND_POSE = (0.0, 0.8, 1.0, math.pi)
#: The Oracle sweep: poses around and facing the hand (azimuth, elevation, distance, yaw):
#: four sides and the top at 0.3 m, and a wider oblique view.
ORACLE_POSES: tuple[tuple[float, float, float, float], ...] = (
    (0.0, 0.35, 0.3, 0.0),
    (math.pi / 2, 0.35, 0.3, 0.0),
    (math.pi, 0.35, 0.3, 0.0),
    (-math.pi / 2, 0.35, 0.3, 0.0),
    (0.0, math.pi / 2, 0.3, 0.0),
    (math.pi / 4, 0.8, 0.5, 0.0),
)


def recorded_pose(pose: list[float] | tuple[float, ...]) -> tuple[float, float, float, float]:
    """A camera-bot pose as an evaluation recorded it (``end_pose``), clipped back into the
    bot's ranges: recorded to 6 decimals, a pose at an end of a range (azimuth pi, a corner the
    agent drives to) can lie 1e-6 outside it; clipped back, it is the pose the bot held."""
    azimuth, elevation, distance, yaw = (min(max(float(x), lo), hi) for x, (lo, hi) in zip(pose, CAMBOT_RANGES))
    return azimuth, elevation, distance, yaw


def agent_end_poses(ours: dict[str, Any], targets: tuple[str, ...] | None = None) -> dict[str, tuple[float, float, float, float]]:
    """Per target of an Ours evaluation (its ``eval/agent.json``), the camera bot's pose at the
    end of its most typical episode: the medoid of the episodes' end camera positions (the one
    nearest, summed, to all the others). A pose the agent did take, where a per-joint mean
    could fall between two corners of the bot's range that it ends at. These are the Oracle's
    agent-view poses (a seventh still pose per target: does the agent pick a worse view than
    the sweep's best, or is its predictor worse at a good view because the camera moves?).
    ``targets``: only these (default every target evaluated)."""
    poses: dict[str, tuple[float, float, float, float]] = {}
    for name, rec in ours["per_target"].items():
        if targets is not None and name not in targets:
            continue
        if not rec.get("end_pose"):
            raise InputError(
                f"the Ours evaluation of {name!r} has no end_pose (evaluated before 2026-12-24?); "
                "evaluate the run again (looking evaluate RUN) to give the Oracle its agent views"
            )
        pos = np.asarray(rec["end_camera_pos"], dtype=float)
        k = int(np.argmin(np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1).sum(axis=1)))
        poses[name] = recorded_pose(rec["end_pose"][k])
    return poses


def predictor_updates(cfg: RunConfig) -> int:
    """Predictor updates of a predictor-only row of ``cfg``: ``cfg.still_row_updates`` where
    set, else as many as a training run of ``cfg`` takes (the limiter's budget at its end)."""
    if cfg.still_row_updates:
        return cfg.still_row_updates
    r = cfg.replay
    return max(1, int(r.samples_per_insert * max(0, cfg.total_env_steps - r.min_size) / r.batch_size))


def _fixed_pose(base: RunConfig, camera: str, seed: int, pose: tuple[float, ...]) -> RunConfig:
    env = base.env.replace(camera=dataclasses.replace(base.env.camera, kind=camera), camera_pose=tuple(float(x) for x in pose))
    return dataclasses.replace(base, env=env, seed=seed)


def evaluate_fixed_pose(
    cfg: RunConfig, episodes_per_target: int, seed: int, progress: bool = False, desc: str = "predictor", state_dir: Path | None = None
) -> dict[str, Any]:
    """Train a predictor alone on ``cfg``'s fixed camera pose, then evaluate it there
    (``progress``: bars labelled ``desc`` for its collection and fit). ``state_dir``: where
    the training keeps its checkpoints, so that an interrupted job continues
    (:func:`~looking.evaluation.predictor_only.train_predictor_only`)."""
    from looking.evaluation.predictor_only import train_predictor_only

    learner = train_predictor_only(
        cfg, predictor_episodes(cfg), predictor_updates(cfg), seed=seed, camera_policy="zero", progress=progress, desc=desc, state_dir=state_dir
    )
    return _fixed_pose_result(cfg, learner, episodes_per_target, seed)


def predictor_episodes(cfg: RunConfig) -> int:
    """Episodes a predictor-only row of ``cfg`` collects: the training run's experience (a
    quarter of it made a still pose's fit worse, docs/notebook/table1-2026-12-24.md)."""
    return max(1, cfg.total_env_steps // cfg.env.steps_per_episode)


def _fixed_pose_result(cfg: RunConfig, learner: Any, episodes_per_target: int, seed: int) -> dict[str, Any]:
    """A fixed-pose row's evaluation (held-out seed ``seed + EVAL_SEED_OFFSET``) with its budget and pose."""
    from looking.evaluation.rollouts import evaluate_learner

    result = evaluate_learner(cfg, learner, "zero", episodes_per_target, seed + EVAL_SEED_OFFSET)
    result.update(env_steps=predictor_episodes(cfg) * cfg.env.steps_per_episode, updates=learner.updates, pose=list(cfg.env.camera_pose))
    return result


def run_baseline(
    method: str,
    base: RunConfig,
    camera: str,
    seed: int,
    out: Path,
    episodes_per_target: int = 5,
    progress: bool = True,
    poses: tuple[tuple[float, float, float, float], ...] | None = None,
    pose_indices: tuple[int, ...] | None = None,
) -> Path | None:
    """Train and evaluate one method into ``out``; returns ``out/eval/agent.json``.

    Resumable: a training run continues from its checkpoint, an Oracle sweep from the poses
    already done (``out/poses/K.json``), and a predictor-only job (Blind, an Oracle pose) from
    its own checkpoint in ``out/partial/`` (removed when its result is written); a finished
    job returns at once. ``poses``: the
    Oracle's sweep (default :data:`ORACLE_POSES`). ``pose_indices``: the Oracle computes
    only these of its poses, so that several processes (or machines sharing ``out``) can
    split one sweep; whichever finds every pose done writes the result, and until then
    this returns None.
    """
    if method not in METHODS:
        raise ConfigError(f"method={method!r} is unknown; allowed {', '.join(METHODS)}")
    if camera not in ("conventional", "foveal"):
        raise ConfigError(f"camera={camera!r} is invalid; allowed 'conventional' or 'foveal'")
    out = Path(out)
    result_path = out / "eval" / "agent.json"
    if result_path.exists():
        log.info("%s is done", result_path)
        return result_path
    meta = {"method": method, "camera": camera, "seed": seed, "preset": base.preset}
    if method in TRAINED_METHODS:
        from looking.evaluation.rollouts import evaluate_run
        from looking.training import train

        cfg = method_config(method, base, camera, seed)
        resume = latest_checkpoint(out) is not None
        if not resume and (out / "config.json").exists():
            raise RunExists(f"{out} holds a run without a checkpoint (killed at its start?); remove it to start again")
        summary = train(None if resume else cfg, out, resume=resume, progress=progress)
        if summary["stopped_early"]:  # Ctrl-C: a half-trained run must not be evaluated as done
            raise KeyboardInterrupt(f"{out} was interrupted; run the same command again to continue it")
        result = evaluate_run(str(out), episodes_per_target, None, seed + EVAL_SEED_OFFSET)  # the run's evaluation policy
    elif method == "blind":
        cfg = _fixed_pose(base, camera, seed, BLIND_POSE)
        result = evaluate_fixed_pose(cfg, episodes_per_target, seed, progress, desc="blind", state_dir=_partial_dir(out, "blind"))
        result["config"] = config_to_dict(cfg)
    else:
        result = _oracle(base, camera, seed, out, episodes_per_target, poses or ORACLE_POSES, progress, pose_indices)
        if result is None:
            return None
    result.update(meta)
    write_atomic_text(result_path, json.dumps(result))
    _remove_partial(out, "blind")
    return result_path


def run_still_rows(
    base: RunConfig,
    camera: str,
    seed: int,
    blind_out: Path,
    oracle_out: Path,
    episodes_per_target: int = 5,
    progress: bool = True,
    poses: tuple[tuple[float, float, float, float], ...] | None = None,
    agent_poses: dict[str, tuple[float, float, float, float]] | None = None,
) -> tuple[Path, Path]:
    """The Blind row and every Oracle pose of one camera and seed from one hand
    (:mod:`looking.evaluation.still_rows`): one collection for all of them, each row's fit
    its own. Writes what :func:`run_baseline` writes for ``blind`` into ``blind_out`` and for
    ``oracle`` into ``oracle_out`` (its ``poses/K.json`` and result), the same rows as those
    jobs alone. Resumable like them: rows already done are not computed again, and the
    shared collection and each fit continue from ``oracle_out/partial/still/``.

    ``agent_poses`` (target -> pose, :func:`agent_end_poses`): the Ours run's typical end view
    per target, each a still pose of the Oracle's besides the sweep (``poses/agent-T.json``;
    targets that end at the same pose share one fit)."""
    from looking.evaluation.still_rows import StillRow, train_still_rows

    poses = poses or ORACLE_POSES
    blind_out, oracle_out = Path(blind_out), Path(oracle_out)
    blind_path = blind_out / "eval" / "agent.json"
    # Each row's name, and where its results go (an agent view that two targets share: both files).
    rows = {StillRow(f"pose-{k}", tuple(poses[k])): [_pose_path(oracle_out, k)] for k in oracle_poses_left(oracle_out, len(poses))}
    by_pose: dict[tuple[float, ...], list[str]] = {}
    for target, pose in (agent_poses or {}).items():
        if not _agent_pose_path(oracle_out, target).exists():
            by_pose.setdefault(tuple(round(float(x), 4) for x in pose), []).append(target)
    for pose, targets in by_pose.items():
        rows[StillRow(f"agent-{targets[0]}", pose)] = [_agent_pose_path(oracle_out, t) for t in targets]
    if not blind_path.exists():
        rows = {StillRow("blind", BLIND_POSE): [blind_path], **rows}
    if rows:
        row_base = dataclasses.replace(base, env=base.env.replace(camera=dataclasses.replace(base.env.camera, kind=camera)), seed=seed)
        state_dir = _partial_dir(oracle_out, "still")
        learners = train_still_rows(row_base, list(rows), predictor_episodes(base), predictor_updates(base), seed, state_dir, progress)
        for row, paths in rows.items():
            cfg = row.config(row_base)
            result = _fixed_pose_result(cfg, learners[row.name], episodes_per_target, seed)
            if row.name == "blind":
                result.update(config=config_to_dict(cfg), method="blind", camera=camera, seed=seed, preset=base.preset)
            for path in paths:
                write_atomic_text(path, json.dumps(result))
        _remove_partial(oracle_out, "still")
    oracle = run_baseline("oracle", base, camera, seed, oracle_out, episodes_per_target, progress, poses)  # every pose is done: assembles
    return blind_path, oracle


def _partial_dir(out: Path, name: str) -> Path:
    """Where a predictor-only job of ``out`` (``blind``, ``pose-K``) keeps its checkpoints until its result is written."""
    return Path(out) / "partial" / name


def _remove_partial(out: Path, name: str) -> None:
    """Remove a finished job's checkpoints (a collection's episodes take about a GB), and
    ``out/partial`` once it is empty."""
    shutil.rmtree(_partial_dir(out, name), ignore_errors=True)
    with contextlib.suppress(OSError):  # another job's checkpoints are still there
        (Path(out) / "partial").rmdir()


def oracle_best_pose(pose_results: dict[Any, dict[str, Any]], sensor: str) -> Any:
    """The Oracle's pose for one sensor: of the poses measured (index -> that pose's result,
    as ``OUT/poses/K.json`` holds it; an agent view's key is its file's name, ``agent-T``),
    the one with the lowest mean end-of-episode L; on a tie the lowest index, the sweep's
    poses before the agent views."""
    order = sorted(pose_results, key=lambda k: (1, 0, k) if isinstance(k, str) else (0, k, ""))
    return min(order, key=lambda k: pose_results[k]["summary"][sensor]["end_L"])


def _pose_path(out: Path, k: int) -> Path:
    """Where an Oracle sweep in ``out`` keeps pose ``k``'s result (each share writes its own)."""
    return Path(out) / "poses" / f"{k}.json"


def _agent_pose_path(out: Path, target: str) -> Path:
    """Where an Oracle in ``out`` keeps the result of ``target``'s agent view (:func:`agent_end_poses`)."""
    return Path(out) / "poses" / f"agent-{target}.json"


def _agent_views(out: Path) -> dict[str, dict[str, Any]]:
    """The agent views measured in an Oracle's ``out`` (``agent-T`` -> result), by name."""
    return {p.stem: json.loads(p.read_text()) for p in sorted((Path(out) / "poses").glob("agent-*.json"))}


def oracle_poses_left(out: Path, num_poses: int) -> list[int]:
    """The poses of an Oracle sweep in ``out`` whose result file (``out/poses/K.json``) is not written yet."""
    return [k for k in range(num_poses) if not _pose_path(out, k).exists()]


def _agent_view_record(view: dict[str, Any], target: str, sweep: list[dict[str, Any]]) -> dict[str, Any]:
    """An agent view's entry in the Oracle's result: its pose, its end L per sensor (mean), and on
    its own target's episodes the per-episode end L and hand digests, its own and those of the
    sweep's best pose for that target."""
    k = oracle_best_pose(dict(enumerate(sweep)), target)
    rec, best = view["per_target"][target], sweep[k]["per_target"][target]
    return {
        "pose": view["pose"],
        "mean_end_L": {n: v["end_L"] for n, v in view["summary"].items()},
        "end_L": rec["end_L"],
        "hand_digest": rec.get("hand_digest"),
        "sweep_best": {"pose_index": k, "end_L": best["end_L"], "hand_digest": best.get("hand_digest")},
    }


def _oracle(
    base: RunConfig,
    camera: str,
    seed: int,
    out: Path,
    episodes_per_target: int,
    poses: tuple[tuple[float, ...], ...],
    progress: bool = False,
    only: tuple[int, ...] | None = None,
) -> dict[str, Any] | None:
    """The Oracle sweep: per sensor, the pose with the lowest mean end-of-episode error.
    ``only``: compute just these poses; None is returned while others are not done."""
    if only is not None and not set(only) <= set(range(len(poses))):
        raise ConfigError(f"pose indices {sorted(set(only) - set(range(len(poses))))} are out of range; the sweep has poses 0 to {len(poses) - 1}")
    for k in oracle_poses_left(out, len(poses)):
        if only is not None and k not in only:
            continue
        log.info("oracle pose %d/%d: %s", k + 1, len(poses), poses[k])
        cfg = _fixed_pose(base, camera, seed, poses[k])
        res = evaluate_fixed_pose(
            cfg, episodes_per_target, seed, progress, desc=f"oracle pose {k + 1}/{len(poses)}", state_dir=_partial_dir(out, f"pose-{k}")
        )
        write_atomic_text(_pose_path(out, k), json.dumps(res))
        _remove_partial(out, f"pose-{k}")
    # (another process may have finished its share meanwhile)
    left = oracle_poses_left(out, len(poses))
    if left:
        log.info("oracle poses %s of %d not done yet", ", ".join(map(str, left)), len(poses))
        return None
    per_pose = [json.loads(_pose_path(out, k).read_text()) for k in range(len(poses))]
    agent = _agent_views(out)
    candidates: dict[Any, dict[str, Any]] = {**dict(enumerate(per_pose)), **agent}
    # Shares computed by other processes must be the same experiment: budget and episodes.
    shapes = {(p["env_steps"], p["updates"], tuple((n, len(r["end_L"])) for n, r in p["per_target"].items())) for p in candidates.values()}
    if len(shapes) > 1:
        raise ConfigError(
            f"the pose files in {out / 'poses'} disagree on budget, targets or episodes per target "
            "(shares run with other settings?); remove the odd ones and run them again"
        )
    names = list(per_pose[0]["per_target"])
    per_target, summary, best = {}, {}, {}
    for name in names:
        k = oracle_best_pose(candidates, name)
        per_target[name] = candidates[k]["per_target"][name]
        summary[name] = candidates[k]["summary"][name]
        best[name] = {"pose_index": k, "pose": list(poses[k]) if isinstance(k, int) else candidates[k]["pose"]}
    cfg = _fixed_pose(base, camera, seed, poses[0])
    # A fit that two agent views share is counted once.
    distinct = {**dict(enumerate(per_pose)), **{tuple(r["pose"]): r for r in agent.values()}}
    return {
        "per_target": per_target,
        "summary": summary,
        "best_pose": best,
        "poses": [list(p) for p in poses],
        "pose_end_L": [{n: p["summary"][n]["end_L"] for n in names} for p in per_pose],
        # The Ours run's typical end view per target as a still pose of its own (agent_end_poses),
        # with the sweep's best on the same episodes, for Table 1's report (analysis.table.agent_view_steps).
        "agent_views": {k.removeprefix("agent-"): _agent_view_record(r, k.removeprefix("agent-"), per_pose) for k, r in agent.items()},
        "env_steps": sum(p["env_steps"] for p in distinct.values()),
        "updates": sum(p["updates"] for p in distinct.values()),
        "config": config_to_dict(cfg),
    }
