"""Every still-camera row of a seed from one hand: one physics stream, each row's view rendered from it.

The hand's motion does not depend on the camera (the camera bot has no constraint rows in
MuJoCo's solver, so the hand is the same bit for bit wherever it looks:
``tests/test_env.py``). The predictor-only rows of Table 1 (Blind, each Oracle pose; and the
still Random and Geometric views of a probe) therefore watch the same episodes, and one
world can play them all:

* the hand, the box, the lights and the sensors are simulated and read once per step;
* each row's camera is placed where that row's own job would have it (a fixed pose, the
  episode's reset draw, or the draw's position with the yaw pointed at the hand) and
  renders its view of that state;
* each row's episodes go into a replay of its own, exactly the replay that the row's own
  job (:func:`~looking.evaluation.predictor_only.train_predictor_only`) would collect, and
  its predictor is then fitted by that job's code from that collection.

So a row trained here is the row trained alone, bit for bit on one install
(``tests/test_still_rows.py``), and the rows are paired episode by episode by construction.
Only the collection is shared: the fit is each row's own. Stacking the rows' predictors with
``torch.func.vmap`` was measured slower on this machine's CPU (1.9x the time of a loop over
the rows, 2026-12-23), so the rows are fitted one after another.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import logging
import math
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from tqdm import tqdm

from looking.config import RunConfig, config_to_dict
from looking.env.gym import LookAtEnv
from looking.errors import ConfigError
from looking.evaluation.metrics import episode_metrics, hand_digest
from looking.evaluation.predictor_only import _job, claim
from looking.learner import Learner
from looking.machine import resolve_device
from looking.replay import Episode, Replay
from looking.training.actor import Actor, run_episode
from looking.training.checkpoint import RunLock, load_replay, write_atomic, write_atomic_text

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class StillRow:
    """One still-camera row: its name and where its camera is in each episode.

    ``pose``: a fixed (azimuth, elevation, distance, yaw) for every episode (Blind, an Oracle
    pose); None: the episode's reset draw (a random still view, the Random row's). With
    ``look_at_hand`` the draw's position, with the yaw pointed at the hand at every step
    (``EnvConfig.yaw_control = "look_at_hand"``, the Geometric row's); it needs ``pose=None``.
    ``poses``: a probe's row, not a Table 1 row: episode k of the collection holds the camera
    at ``poses[k % len(poses)]`` (the views of a list, such as a trained agent's end poses, in
    equal shares); it needs ``pose=None``, and its own job is this collection only.
    """

    name: str
    pose: tuple[float, float, float, float] | None = None
    look_at_hand: bool = False
    poses: tuple[tuple[float, float, float, float], ...] = ()

    def __post_init__(self) -> None:
        if self.look_at_hand and self.pose is not None:
            raise ConfigError(f"still row {self.name!r}: look_at_hand takes its position from the reset draw; give pose=None")
        if self.poses and (self.pose is not None or self.look_at_hand):
            raise ConfigError(f"still row {self.name!r}: poses gives each episode its pose; give pose=None and no look_at_hand")
        if any(len(p) != 4 for p in self.poses):
            raise ConfigError(f"still row {self.name!r}: each of poses is (azimuth, elevation, distance, yaw)")
        if not self.name or "/" in self.name or self.name.startswith("."):
            raise ConfigError(f"still row name {self.name!r} is not a directory name")

    def config(self, base: RunConfig) -> RunConfig:
        """The row's config as a job of its own: ``base`` with this camera."""
        pose = None if self.pose is None else tuple(float(x) for x in self.pose)
        env = base.env.replace(camera_pose=pose, yaw_control="look_at_hand" if self.look_at_hand else "agent")
        return dataclasses.replace(base, env=env)


def one_hand(cfg: RunConfig, rows: list[StillRow]) -> tuple[LookAtEnv, RowViews]:
    """The world that plays every row's episodes (its own camera at the reset draw, rendering
    nothing itself) and the rows' views of it."""
    env = LookAtEnv(cfg.env.replace(camera_pose=None, yaw_control="agent"))
    env.render_observation = False
    return env, RowViews(env, rows)


class RowViews:
    """The rows' views of one world's current state, each as its row's own world would render it.

    A fixed pose's camera frame is computed once (it depends on the camera bot's joints
    only) and swapped into the world's data for its render (a list's poses: each frame once,
    the episode's own swapped in); the world's own camera is the
    reset draw (the Random row's view); a Geometric view is rendered from a copy of the
    state with the yaw set as :meth:`~looking.env.task.LookAtTask._point_at_hand` sets it.
    """

    def __init__(self, env: LookAtEnv, rows: list[StillRow]) -> None:
        self.task, self.rows = env.task, rows
        m = self.task.model
        self._scratch = mujoco.MjData(m)
        self._cam = self.task.ids.camera
        # each row's camera frames: one for a fixed pose, one per pose of a list
        self._frames = {row.name: [self._frame(p) for p in ((row.pose,) if row.pose is not None else row.poses)] for row in rows}
        self._yaw_parent = m.body_parentid[m.joint("cambot:yaw").bodyid[0]]
        self.start_episode(0)

    def _frame(self, pose: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
        """The camera's position and orientation at a camera-bot pose (its joints alone set them)."""
        m, s = self.task.model, self._scratch
        s.qpos[self.task.ids.cambot_qpos] = pose
        mujoco.mj_kinematics(m, s)
        mujoco.mj_camlight(m, s)
        return s.cam_xpos[self._cam].copy(), s.cam_xmat[self._cam].copy()

    def start_episode(self, index: int) -> None:
        """Place every row's camera for episode ``index`` of the collection (a list's pose in turn)."""
        self._fixed: dict[str, tuple[np.ndarray, np.ndarray]] = {name: frames[index % len(frames)] for name, frames in self._frames.items() if frames}

    def render(self) -> list[np.ndarray]:
        """Each row's (N, R, R, 3) view, in row order."""
        task, d = self.task, self.task.data
        views = []
        for row in self.rows:
            if row.name in self._fixed:
                pos, mat = d.cam_xpos[self._cam].copy(), d.cam_xmat[self._cam].copy()
                d.cam_xpos[self._cam], d.cam_xmat[self._cam] = self._fixed[row.name]
                try:
                    views.append(task.render_agent())
                finally:
                    d.cam_xpos[self._cam], d.cam_xmat[self._cam] = pos, mat
            elif row.look_at_hand:
                views.append(self._render_looking_at_hand())
            else:
                views.append(task.render_agent())
        return views

    def play_episode(self, env: LookAtEnv, index: int = 0) -> list[Episode]:
        """Episode ``index`` of the collection in ``env`` (this world) with the camera still, as
        each row's episode."""
        self.start_episode(index)
        zeros = np.zeros(4, dtype=np.float32)
        _, info = env.reset()
        frames, sensors = [self.render()], [info["sensors"]]
        truncated = False
        while not truncated:
            _, _, _, truncated, info = env.step(zeros)
            frames.append(self.render())
            sensors.append(info["sensors"])
        sensor_array = np.stack(sensors).astype(np.float32)
        actions = np.zeros((len(sensors) - 1, 4), dtype=np.float32)
        return [Episode(np.stack([f[k] for f in frames]), sensor_array, actions, int(info["target_index"])) for k in range(len(self.rows))]

    def _render_looking_at_hand(self) -> np.ndarray:
        m, d, ids, s = self.task.model, self.task.data, self.task.ids, self._scratch
        p = self._yaw_parent
        v = d.xmat[p].reshape(3, 3).T @ (d.xpos[ids.key_bodies].mean(axis=0) - d.xpos[p])
        s.qpos[:] = d.qpos
        s.mocap_pos[:], s.mocap_quat[:] = d.mocap_pos, d.mocap_quat
        s.qpos[ids.cambot_qpos[3]] = math.atan2(-v[1], -v[0])
        mujoco.mj_kinematics(m, s)
        mujoco.mj_camlight(m, s)
        return self.task.renderer.render_scales(s, ids.camera, self.task.geometry, self.task.agent_option)


def _capacity(cfg: RunConfig, episodes: int) -> int:
    return max(episodes * (cfg.env.steps_per_episode + 1), 100)  # as a predictor job's


def collect_still_rows(
    cfg: RunConfig,
    rows: list[StillRow],
    episodes: int,
    state_dir: Path,
    progress: bool = False,
    checkpoint_every_s: float | None = None,
) -> dict[str, Path]:
    """Play ``episodes`` episodes of seed ``cfg.seed`` once and write each row's collection,
    ``state_dir/<row>/replay.npz``, as that row's own predictor job would have collected it.

    Resumable: every ``checkpoint_every_s`` seconds (default: ``cfg.checkpoint_every_s``,
    at least 15 minutes, since a checkpoint writes every row's replay) and on Ctrl-C, the
    rows' replays so far and the world's generator go to ``state_dir/collect/``; the same
    call continues from there. Returns the rows' collection files.
    """
    names = [r.name for r in rows]
    if len(set(names)) != len(names):
        raise ConfigError(f"still rows need distinct names, got {names}")
    state_dir = Path(state_dir)
    done = {r.name: state_dir / r.name / "replay.npz" for r in rows}
    if all(p.exists() for p in done.values()):
        return done
    every = max(cfg.checkpoint_every_s, 900.0) if checkpoint_every_s is None else checkpoint_every_s
    env, views = one_hand(cfg, rows)
    shape = env.observation_space["image"].shape
    replays = {r.name: Replay(_capacity(cfg, episodes), shape, len(cfg.env.target_sensors), cfg.agent.n_step, seed=cfg.seed) for r in rows}
    partial = state_dir / "collect"
    state_file = partial / "state.json"
    collected = 0
    if state_file.exists():
        state = json.loads(state_file.read_text())
        collected = int(state["collected"])
        for name, replay in replays.items():
            load_replay(replay, partial / f"{name}.npz")
        env.reset(seed=0)  # creates the generator; its state is replaced next
        env.np_random.bit_generator.state = state["env_rng"]
        log.info("continuing the still rows' collection in %s: %d of %d episodes", partial, collected, episodes)
    else:
        env.reset(seed=cfg.seed)  # as a predictor job starts its world

    def checkpoint() -> None:  # the episodes done, and the generator as the next one starts
        for name, replay in replays.items():
            write_atomic(partial / f"{name}.npz", replay.save)
        write_atomic_text(state_file, json.dumps({"collected": collected, "env_rng": episode_start_rng}))

    bar = tqdm(total=episodes, initial=collected, desc=f"{len(rows)} still rows: collect", unit="episode", disable=not progress)
    last = time.monotonic()
    episode_start_rng = env.np_random.bit_generator.state
    try:
        while collected < episodes:
            episode_start_rng = env.np_random.bit_generator.state
            for row, episode in zip(rows, views.play_episode(env, collected)):
                replays[row.name].add_episode(episode)
            collected += 1
            bar.update(1)
            if collected < episodes and time.monotonic() - last >= every:
                checkpoint()
                last = time.monotonic()
    except KeyboardInterrupt as exc:
        checkpoint()
        raise KeyboardInterrupt(f"the still rows' collection in {state_dir} was interrupted; run the same command again to continue it") from exc
    finally:
        bar.close()
        env.close()
    for name, replay in replays.items():
        write_atomic(done[name], replay.save)
    shutil.rmtree(partial, ignore_errors=True)
    return done


def train_still_rows(
    cfg: RunConfig,
    rows: list[StillRow],
    episodes: int,
    updates: int,
    seed: int,
    state_dir: Path,
    progress: bool = False,
    checkpoint_every_s: float = 300.0,
    after_update: Callable[[str, int, Learner], None] | None = None,
) -> dict[str, Learner]:
    """Each row's predictor, as :func:`~looking.evaluation.predictor_only.train_predictor_only`
    would train it alone (``episodes`` episodes of seed ``seed``, ``updates`` updates), from
    one shared collection. ``state_dir/<row>/`` is that row's own job directory (its
    ``job.json``, collection and checkpoints), so an interrupted call continues each row
    where it stopped. The caller removes ``state_dir`` once its results are written.
    ``after_update``: called with the row's name, its updates done and its learner after each
    of its updates (learning curves of every row from one collection)."""
    if cfg.backend == "warp":
        raise ConfigError("still rows render on the CPU world; run them with --backend cpu (the fit still uses --device)")
    resolve_device(cfg.device)
    state_dir = Path(state_dir)
    job_cfgs = {r.name: dataclasses.replace(r.config(cfg), seed=seed) for r in rows}
    learners = {}
    with RunLock(state_dir):
        for row in rows:  # the same job.json as the row's own job, checked before any work
            job = {"config": config_to_dict(row.config(cfg)), "episodes": episodes, "updates": updates, "seed": seed, "camera_policy": "zero"}
            claim(state_dir / row.name, {**job, "poses": [list(map(float, p)) for p in row.poses]} if row.poses else job)
        collect_still_rows(dataclasses.replace(cfg, seed=seed), rows, episodes, state_dir, progress)
        for k, row in enumerate(rows):
            job_cfg = dataclasses.replace(job_cfgs[row.name], milestone_every_steps=0, checkpoint_every_s=checkpoint_every_s, checkpoint_replay=True)
            job_dir = state_dir / row.name
            callback = None if after_update is None else functools.partial(after_update, row.name)
            with RunLock(job_dir):
                learners[row.name] = _job(job_cfg, episodes, updates, "zero", progress, f"{row.name} ({k + 1}/{len(rows)})", callback, job_dir)
    return learners


def compare_views(
    cfg: RunConfig,
    poses: dict[str, tuple[float, float, float, float] | None],
    episodes: int,
    updates: int,
    eval_episodes: int,
    seed: int = 0,
    eval_seed: int = 123,
    close_m: float = 0.6,
) -> dict[str, Any]:
    """Predictors trained alone on different camera views, scored on the same hand motions.

    For each name in ``poses`` (a fixed camera pose, or None for the Random baseline's
    random still views), fit a predictor as
    :func:`~looking.evaluation.predictor_only.train_predictor_only` would, all of them from one
    hand (:func:`train_still_rows`), and score it on
    ``eval_episodes`` held-out episodes. Every method trains on episodes of seed ``seed``
    and is scored on episodes of seed ``eval_seed``: the camera pose is drawn from the RNG
    whether or not it is used, so the hand's motion, the box and the lighting are the same
    episode by episode across methods, and the differences are paired.

    Returns ``{"per_method": {name: {"end_L": [...], "mean_L": [...], "end_KL": [...],
    "mean_KL": [...], "hand_digest": [...]}}, "summary": {name: {same keys: mean}}, "paired": {"A-B": {"mean",
    "se"}} (end_L differences, every pair; L in the paper's cross-entropy unit),
    "hand_motion_paired": bool, "strata": {...}}``. With a random-view method in ``poses``,
    ``strata`` splits its evaluation episodes by whether the target was in view and closer
    than ``close_m`` at the episode's end (the views that could inform its predictor) and
    gives every method's mean end_L on each part.
    """
    target = cfg.env.target_sensors[0]
    per_method: dict[str, dict[str, list[float]]] = {}
    sensors_by_method: dict[str, list[np.ndarray]] = {}
    informative: list[bool] | None = None
    rows = [StillRow(name, pose) for name, pose in poses.items()]
    with tempfile.TemporaryDirectory(prefix="compare-views-") as tmp:  # one hand for every view's training
        learners = train_still_rows(cfg, rows, episodes, updates, seed, Path(tmp))
    for name, pose in poses.items():
        method_cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, camera_pose=pose))
        learner = learners[name]
        env = LookAtEnv(method_cfg.env)
        actor = Actor(learner.agent, len(cfg.env.target_sensors), 0.0, np.random.default_rng(seed), policy="zero")
        env.reset(seed=eval_seed)
        rec: dict[str, list[float]] = {"end_L": [], "mean_L": [], "end_KL": [], "mean_KL": [], "hand_digest": []}
        sensors_by_method[name] = []
        flags = []
        for _ in range(eval_episodes):
            episode, traj = run_episode(env, actor, explore=False, options={"target_index": 0})
            m = episode_metrics(learner, episode)
            for key in ("end_L", "mean_L", "end_KL", "mean_KL"):
                rec[key].append(m[key])
            rec["hand_digest"].append(hand_digest(episode.sensors))
            sensors_by_method[name].append(episode.sensors)
            target_pos = env.task.sensors.locations(env.task.data)[0]
            flags.append(bool(traj.target_visible[-1][0]) and float(np.linalg.norm(traj.camera_pos[-1] - target_pos)) < close_m)
        env.close()
        per_method[name] = rec
        if pose is None:
            informative = flags
    names = list(poses)
    first = sensors_by_method[names[0]]
    hand_motion_paired = all(np.array_equal(first[i], sensors_by_method[n][i]) for n in names[1:] for i in range(eval_episodes))
    paired = {}
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            diff = np.asarray(per_method[a]["end_L"]) - np.asarray(per_method[b]["end_L"])
            paired[f"{a}-{b}"] = {
                "mean": float(diff.mean()),
                "se": float(diff.std(ddof=1) / np.sqrt(len(diff))) if len(diff) > 1 else float("nan"),
            }
    strata: dict[str, Any] = {}
    if informative is not None:
        mask = np.asarray(informative)
        strata = {"close_m": close_m, "informative_fraction": float(mask.mean())}
        for part, sel in (("informative", mask), ("uninformative", ~mask)):
            strata[part] = {n: float(np.mean(np.asarray(per_method[n]["end_L"])[sel])) if sel.any() else None for n in names}
    return {
        "target": target,
        "episodes": episodes,
        "updates": updates,
        "eval_episodes": eval_episodes,
        "per_method": per_method,
        "summary": {n: {k: float(np.mean(v)) for k, v in rec.items() if k != "hand_digest"} for n, rec in per_method.items()},
        "paired": paired,
        "hand_motion_paired": hand_motion_paired,
        "strata": strata,
    }
