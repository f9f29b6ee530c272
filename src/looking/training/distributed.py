"""Acting on Ray: the in-process run's parts behind Ray actors (Acme's layout), as an acting source of the one loop.

Processes (``looking train --actors N``):

* N :class:`ActorWorker` Ray actors. Each steps ``num_envs`` environments with its own
  CPU copy of the policy, plays ``episodes_per_push`` whole episodes per call and inserts
  them into replay in one call. Before each episode it waits while the limiter says the
  learner is behind: actors wait when the learner is slow.
* One :class:`ReplayService` Ray actor on the driver's node: the same :class:`Replay`
  and :class:`RateLimiter` as the in-process run. Episodes go from actors to it through
  Ray's object store; only sampled batches reach the learner.
* The learner, in this (the driver's) process and on its GPU where present: the same
  :class:`~looking.learner.Learner` and loop (:class:`~looking.training.loop.Run`), with
  :class:`RayActors` as its acting source. It keeps two sample requests in flight, waits when
  replay refuses (the learner waits when actors are slow), and publishes the agent's
  weights every ``weights_every_updates`` updates; each actor call carries the newest.
  Every transition keeps the version that acted, logged as policy lag.
* An evaluator: an ActorWorker without exploration noise or replay. Every
  ``eval_every_s`` it plays one episode (targets in turn); the learner's predictor scores
  it into the same ``episode`` records the in-process run writes.

Supervision: a call that fails (the process was killed, or its environment raised) makes
the driver replace that worker with a fresh one (a new seed) and count the restart. At
the step budget or on Ctrl-C the learner drains the limiter's budget, checkpoints, and
every Ray process is ended (Ray itself is shut down when this run started it).
"""

from __future__ import annotations

import collections
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import ray
import torch

from looking.config import RunConfig
from looking.env.gym import LookAtEnv
from looking.env.reset import reset_options
from looking.errors import ConfigError
from looking.learner import build_networks
from looking.replay import Batch, Episode, RateLimiter, Replay
from looking.training.actor import run_episode, training_actor
from looking.training.loop import Acted, ActingSource

log = logging.getLogger(__name__)

#: Sample requests the learner keeps in flight, so that sampling overlaps learning.
PREFETCH = 2
#: Collect calls queued per actor, so that an actor never idles between calls.
CALLS_IN_FLIGHT = 2


class ReplayService:
    """Replay and its samples-per-insert limiter behind one Ray actor (one per run).

    Args:
        capacity, frame_shape, num_sensors, n_step, seed: as :class:`Replay`.
        samples_per_insert, min_size, batch_size, tolerance_batches: as :class:`RateLimiter`.
        limited: False turns the limiter off (benchmarks of acting alone).
    """

    def __init__(
        self,
        capacity: int,
        frame_shape: tuple[int, ...],
        num_sensors: int,
        n_step: int,
        seed: int,
        samples_per_insert: float,
        min_size: int,
        batch_size: int,
        tolerance_batches: float,
        limited: bool = True,
    ) -> None:
        self.replay = Replay(capacity, frame_shape, num_sensors, n_step, seed=seed)
        self.limiter = RateLimiter(samples_per_insert, min_size, batch_size, tolerance_batches)
        self.limited = limited

    def counters(self) -> dict[str, int]:
        """Transitions inserted and sampled, slots and episodes held."""
        r = self.replay
        return {"inserted": r.inserted, "sampled": r.sampled, "size": r.size, "episodes": r.num_episodes}

    def can_insert(self) -> bool:
        """Whether an actor may play and insert another episode now."""
        return not self.limited or self.limiter.can_insert(self.replay.inserted, self.replay.sampled)

    def insert(self, episodes: list[Episode]) -> dict[str, int]:
        """Append whole episodes (always accepted: actors ask :meth:`can_insert` first)."""
        for episode in episodes:
            self.replay.add_episode(episode)
        return self.counters()

    def sample(self, batch_size: int) -> tuple[Batch | None, dict[str, int]]:
        """A batch, or None while the limiter makes the learner wait; with the counters."""
        if self.limited and not self.limiter.can_sample(self.replay.inserted, self.replay.sampled):
            return None, self.counters()
        return self.replay.sample(batch_size), self.counters()

    def save(self, path: str) -> dict[str, int]:
        """Write the buffer (on this actor's node) and return the counters it holds."""
        self.replay.save(Path(path))
        return self.counters()

    def load(self, path: str) -> dict[str, int]:
        """Restore what :meth:`save` wrote."""
        self.replay.load(Path(path))
        return self.counters()

    def forget_counters(self) -> dict[str, int]:
        """Zero the insert/sample counters (a resume without saved replay refills first)."""
        self.replay.inserted, self.replay.sampled = 0, 0
        return self.counters()


class _RemoteSaver:
    """Adapts the replay service to :func:`save_checkpoint`'s ``replay.save(path)``."""

    def __init__(self, service: Any) -> None:
        self.service = service
        self.counters: dict[str, int] | None = None

    def save(self, path: Path) -> None:
        self.counters = ray.get(self.service.save.remote(str(path)))


class ActorWorker:
    """An acting process: environments, a CPU copy of the agent, the exploration noise.

    Args:
        cfg: the run configuration.
        seed: seed of its environments, noise and initial weights.
        replay: handle of the :class:`ReplayService` to push to (None: return only).
        explore: add exploration noise (False for the evaluator).
    """

    def __init__(self, cfg: RunConfig, seed: int, replay: Any | None = None, explore: bool = True) -> None:
        torch.set_num_threads(1)  # one core per actor; the policy forward is small
        torch.manual_seed(seed)
        seeds = np.random.SeedSequence(seed).generate_state(cfg.num_envs + 1)
        self.envs = [LookAtEnv(cfg.env) for _ in range(cfg.num_envs)]
        for env, s in zip(self.envs, seeds[1:]):
            env.reset(seed=int(s))
        _, self.agent = build_networks(cfg)
        self.agent.eval()
        self.actor = training_actor(self.agent, cfg, np.random.default_rng(int(seeds[0])))
        self.cfg, self.replay, self.explore = cfg, replay, explore
        self.version = 0
        self.episodes = 0

    def pid(self) -> int:
        """This process's id (logged, so that an operator, or a test, can find it)."""
        return os.getpid()

    def gl_renderer(self) -> str:
        """The OpenGL renderer of this process's environments."""
        return self.envs[0].task.renderer.gl_renderer

    def collect(
        self, num_episodes: int, weights: tuple[int, dict[str, torch.Tensor]] | None = None, options: dict | None = None
    ) -> dict[str, Any]:
        """Play ``num_episodes`` episodes with the newest ``weights`` (version, agent state).

        Pushes them to replay in one insert (when it has one) and returns timing: seconds
        acting, waiting for the limiter, and inside the insert call.
        Episodes are returned only when there is no replay (the evaluator).
        """
        stats = {"steps": 0, "episodes": 0, "acting_s": 0.0, "wait_s": 0.0, "ray_s": 0.0}
        if weights is not None:
            self.version = int(weights[0])
            self.agent.load_state_dict(weights[1])
        chunk = []
        for _ in range(num_episodes):
            if self.replay is not None:
                t0 = time.perf_counter()
                while not ray.get(self.replay.can_insert.remote()):
                    time.sleep(0.02)
                stats["wait_s"] += time.perf_counter() - t0
            env = self.envs[self.episodes % len(self.envs)]
            t0 = time.perf_counter()
            # Training episodes follow the reset curriculum; the evaluator's use the env's ranges.
            opts = reset_options(self.cfg, self.version, options) if self.explore else options
            episode, _ = run_episode(env, self.actor, explore=self.explore, version=self.version, options=opts)
            stats["acting_s"] += time.perf_counter() - t0
            stats["steps"] += episode.num_transitions
            stats["episodes"] += 1
            self.episodes += 1
            chunk.append(episode)
        out: dict[str, Any] = {"version": self.version}
        if self.replay is not None:
            t0 = time.perf_counter()
            out["counters"] = ray.get(self.replay.insert.remote(chunk))
            stats["ray_s"] += time.perf_counter() - t0
        else:
            out["episodes"] = chunk
        out["stats"] = stats
        return out


def init_ray(address: str | None, num_cpus: int | None = None) -> bool:
    """Connect to ``address`` or start Ray here (dashboard off); True when this call
    started (and so must shut down) a local Ray."""
    if ray.is_initialized():
        return False
    env_vars = {k: os.environ[k] for k in ("MUJOCO_GL", "PYOPENGL_PLATFORM") if k in os.environ}
    kwargs: dict[str, Any] = {
        "include_dashboard": False,
        "log_to_driver": False,
        "logging_level": logging.WARNING,
        "runtime_env": {"env_vars": env_vars},
    }
    if address:
        ray.init(address=address, **kwargs)
        return False
    ray.init(num_cpus=num_cpus, **kwargs)
    return True


def start_replay_service(
    cfg: RunConfig, frame_shape: tuple[int, ...], capacity: int | None = None, limited: bool = True, seed: int | None = None
) -> Any:
    """The run's :class:`ReplayService` as a Ray actor on this node (see
    :func:`replay_service_options`), sized and limited by ``cfg.replay``; its sampling seed
    is ``cfg.seed + 1`` unless given."""
    r = cfg.replay
    return (
        ray.remote(ReplayService)
        .options(**replay_service_options())
        .remote(
            capacity or r.capacity,
            frame_shape,
            len(cfg.env.target_sensors),
            cfg.agent.n_step,
            cfg.seed + 1 if seed is None else seed,
            r.samples_per_insert,
            r.min_size,
            r.batch_size,
            r.spi_tolerance,
            limited,
        )
    )


def replay_service_options() -> dict[str, Any]:
    """Ray options that put the replay service on this (the driver's) node, using no CPU
    slot: checkpoints are written by it into the run directory."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    node = ray.get_runtime_context().get_node_id()
    return {"num_cpus": 0, "scheduling_strategy": NodeAffinitySchedulingStrategy(node_id=node, soft=False)}


@dataclass
class _Slot:
    """One supervised actor position: its current process and its calls in flight."""

    index: int
    handle: Any = None
    incarnation: int = -1
    pid: int = -1
    refs: collections.deque = field(default_factory=collections.deque)


class RayActors(ActingSource):
    """Acting on Ray (see the module docstring): ``RunConfig.actors`` supervised acting
    processes, a replay service, and an evaluator, for :class:`~looking.training.loop.Run`.

    Args:
        cfg: the resolved configuration (``cfg.actors > 0``).
        device: the learner's device (unused here: the learner lives in the run).
    """

    def __init__(self, cfg: RunConfig, device: torch.device) -> None:
        if cfg.actors < 1:
            raise ConfigError(f"RunConfig.actors={cfg.actors} but a distributed run needs >= 1")
        self.cfg = cfg
        self._owns_ray = False
        self.slots: list[_Slot] = []
        self.evaluator: Any = None
        self.service: Any = None
        self.run: Any = None
        self.actor_restarts = 0
        self.learner_wait_s = self.actor_wait_s = self.actor_ray_s = 0.0
        self.actor_lag = 0
        self.steps_offset = 0  # env steps before a resume whose replay was not saved
        self._final_counters: dict[str, int] = {"inserted": 0, "sampled": 0}  # replay's, after the drain
        probe = LookAtEnv(cfg.env)  # sensor bounds, frame shape, and GL_RENDERER in this log
        self.sensor_bounds, self.frame_shape = probe.task.sensors.bounds, probe.observation_space["image"].shape
        probe.close()
        cpus = os.cpu_count() or 1
        if cfg.ray_address is None and cfg.actors > cpus:
            log.warning("%d actors on %d cores: they will share cores", cfg.actors, cpus)
        try:
            self._owns_ray = init_ray(cfg.ray_address, num_cpus=None if cfg.ray_address else max(cpus, cfg.actors))
            self.service = start_replay_service(cfg, self.frame_shape)
        except BaseException:
            self._shutdown()
            raise

    # -- the source's hooks ---------------------------------------------------------------

    def start(self, run: Any, resumed: bool) -> None:
        self.run = run
        self._publish()
        self._last_published = run.learner.updates
        self.slots = [_Slot(i) for i in range(self.cfg.actors)]
        for slot in self.slots:
            self._spawn(slot)
            for _ in range(CALLS_IN_FLIGHT):
                self._launch(slot)
        if self.cfg.eval_every_s > 0:
            self._spawn_evaluator(0)
        self._samples: collections.deque = collections.deque()
        self._eval_state: dict[str, Any] = {"ref": None, "last": time.monotonic(), "count": 0}
        self._took_batch = False

    def act(self, run: Any) -> Acted:
        """Collect what the actors pushed since the last call (relaunching each), and score a
        finished evaluator episode; at most one batch follows (:meth:`batch`), so the actors
        are polled between every two updates."""
        self._took_batch = False
        acting_s, env_steps, episodes = self._poll_actors(run)
        self._poll_evaluator(run)
        return Acted(env_steps - run.env_steps, episodes - run.episodes, acting_s)

    def batch(self, run: Any) -> tuple[Batch, dict[str, float]] | None:
        if self._took_batch:
            return None
        while len(self._samples) < PREFETCH:
            self._samples.append(self.service.sample.remote(self.cfg.replay.batch_size))
        t0 = time.perf_counter()
        ready, _ = ray.wait([self._samples[0]], timeout=0.05)
        if not ready:
            self.learner_wait_s += time.perf_counter() - t0
            return None
        batch, counters = ray.get(self._samples.popleft())
        if batch is None:  # the limiter holds the learner: actors are behind
            time.sleep(0.01)
            self.learner_wait_s += time.perf_counter() - t0
            return None
        self._took_batch = True
        return batch, self._update_extra(run, counters)

    def after_update(self, run: Any) -> None:
        if run.learner.updates - self._last_published >= self.cfg.weights_every_updates:
            self._publish()
            self._last_published = run.learner.updates

    def finish(self, run: Any) -> None:
        """Score the evaluation in flight, end the actors, and let the learner take the batches
        the limiter still grants (as in-process)."""
        self._poll_evaluator(run, final=not run._stop)
        self._stop_actors()
        while not run._stop:
            batch, counters = ray.get(self.service.sample.remote(self.cfg.replay.batch_size))
            if batch is None:
                break
            run.learn(batch, self._update_extra(run, counters))
        self._final_counters = ray.get(self.service.counters.remote())

    def state(self, run: Any) -> dict[str, Any]:
        counters = ray.get(self.service.counters.remote())  # the run's counters are the service's
        run.env_steps = self.steps_offset + counters["inserted"]
        run.episodes = counters["episodes"]
        return {"steps_offset": self.steps_offset}

    def restore(self, run: Any, state: dict[str, Any], checkpoint: Path) -> None:
        replay_file = checkpoint / "replay.npz"
        if replay_file.exists():
            ray.get(self.service.load.remote(str(replay_file)))
            self.steps_offset = int(state.get("steps_offset", 0))
        else:
            ray.get(self.service.forget_counters.remote())
            self.steps_offset = int(state["env_steps"])
            log.warning("checkpoint has no replay; the resumed run refills replay before learning")

    def replay(self) -> Any:
        return _RemoteSaver(self.service)

    def postfix(self) -> dict[str, Any]:
        return {"restarts": self.actor_restarts}

    def summary(self, run: Any) -> dict[str, Any]:
        counters = self._final_counters
        return {
            "samples_per_insert": counters["sampled"] / max(1, counters["inserted"]),
            "replay_inserted": counters["inserted"],
            "replay_sampled": counters["sampled"],
            "actors": self.cfg.actors,
            "actor_restarts": self.actor_restarts,
            "learner_wait_s": self.learner_wait_s,
            "ray_overhead_fraction": self.actor_ray_s / max(run.acting_s, 1e-9),
        }

    def close(self) -> None:
        """End every Ray process of this run."""
        self._shutdown()

    # -- actors -------------------------------------------------------------------------

    def _seed(self, role: int, index: int, incarnation: int) -> int:
        """A distinct seed per (run seed, resume, role: 0 actor / 1 evaluator, index, incarnation)."""
        return int(np.random.SeedSequence([self.cfg.seed, self.run.resumes, role, index, incarnation]).generate_state(1)[0])

    def _spawn(self, slot: _Slot) -> None:
        slot.incarnation += 1
        slot.handle = (
            ray.remote(ActorWorker).options(num_cpus=1).remote(self.cfg, self._seed(0, slot.index, slot.incarnation), self.service)
        )
        slot.refs.clear()
        slot.pid = ray.get(slot.handle.pid.remote())
        run = self.run
        run.logger.log(
            "actor",
            run.env_steps,
            run.learner.updates,
            {"index": slot.index, "pid": slot.pid, "incarnation": slot.incarnation, "actor_restarts": self.actor_restarts},
        )
        run.logger.flush()  # operators (and tests) look processes up here
        log.info("actor %d (incarnation %d) started, pid %d", slot.index, slot.incarnation, slot.pid)

    def _publish(self) -> None:
        state = {k: v.detach().to("cpu", copy=True).contiguous() for k, v in self.run.learner.agent.state_dict().items()}
        self.weights_ref = ray.put((self.run.learner.updates, state))

    def _launch(self, slot: _Slot) -> None:
        slot.refs.append(slot.handle.collect.remote(self.cfg.episodes_per_push, self.weights_ref))

    def _on_failure(self, slot: _Slot, error: Exception) -> None:
        self.actor_restarts += 1
        log.warning(
            "actor %d (pid %d) failed: %s; restarting it (%d restarts)", slot.index, slot.pid, type(error).__name__, self.actor_restarts
        )
        if self.actor_restarts > self.cfg.max_actor_restarts:
            raise RuntimeError(f"{self.actor_restarts} actor failures, over max_actor_restarts={self.cfg.max_actor_restarts}") from error
        ray.kill(slot.handle, no_restart=True)
        self._spawn(slot)
        for _ in range(CALLS_IN_FLIGHT):
            self._launch(slot)

    def _poll_actors(self, run: Any) -> tuple[float, int, int]:
        """Handle finished actor calls (relaunching each); returns the acting seconds they
        report and the run's env steps and episodes after them."""
        acting_s, env_steps, episodes = 0.0, run.env_steps, run.episodes
        for slot in self.slots:
            while slot.refs:
                ready, _ = ray.wait([slot.refs[0]], timeout=0)
                if not ready:
                    break
                ref = slot.refs.popleft()
                try:
                    out = ray.get(ref)
                except (ray.exceptions.RayActorError, ray.exceptions.RayTaskError, ray.exceptions.ObjectLostError) as error:
                    self._on_failure(slot, error)
                    break
                s = out["stats"]
                acting_s += s["acting_s"]
                self.actor_wait_s += s["wait_s"]
                self.actor_ray_s += s["ray_s"]
                env_steps = self.steps_offset + out["counters"]["inserted"]
                episodes = out["counters"]["episodes"]
                self.actor_lag = run.learner.updates - out["version"]  # weights' age when the push ended
                if not run._stop and env_steps < self.cfg.total_env_steps:
                    self._launch(slot)
        return acting_s, env_steps, episodes

    def _spawn_evaluator(self, count: int) -> None:
        self.evaluator = ray.remote(ActorWorker).options(num_cpus=0).remote(self.cfg, self._seed(1, 0, count), None, False)

    def _poll_evaluator(self, run: Any, final: bool = False) -> None:
        """Score a finished evaluation episode; start the next every ``eval_every_s``.
        ``final``: wait for the one in flight (so that even a short run logs episodes)."""
        if self.cfg.eval_every_s <= 0:
            return
        state = self._eval_state
        ref = state.get("ref")
        if ref is not None:
            ready, _ = ray.wait([ref], timeout=120.0 if final else 0)
            if not ready:
                return
            state["ref"] = None
            try:
                out = ray.get(ref)
            except (ray.exceptions.RayActorError, ray.exceptions.RayTaskError) as error:
                log.warning("evaluator failed (%s); starting a new one", type(error).__name__)
                ray.kill(self.evaluator, no_restart=True)
                self._spawn_evaluator(state["count"])
                return
            for episode in out["episodes"]:
                run.log_episode(episode)
        if not final and (state["count"] == 0 or time.monotonic() - state["last"] >= self.cfg.eval_every_s):
            target = state["count"] % len(self.cfg.env.target_sensors)
            state["ref"] = self.evaluator.collect.remote(1, self.weights_ref, {"target_index": target})
            state["count"] += 1
            state["last"] = time.monotonic()

    def _update_extra(self, run: Any, counters: dict[str, int]) -> dict[str, float]:
        inserted = max(1, counters["inserted"])
        acting = max(run.acting_s, 1e-9)
        return {
            "replay_size": counters["size"],
            "replay_inserted": counters["inserted"],
            "replay_sampled": counters["sampled"],
            "samples_per_insert": counters["sampled"] / inserted,
            "env_steps_per_wall_s": run.env_steps / max(run.logger.wall_s, 1e-9),
            "actor_restarts": self.actor_restarts,
            "actor_policy_lag": self.actor_lag,
            "learner_wait_s": self.learner_wait_s,
            "actor_wait_fraction": self.actor_wait_s / acting,
            "ray_overhead_fraction": self.actor_ray_s / acting,
        }

    def _stop_actors(self) -> None:
        """End the acting processes (their unfinished episodes are dropped)."""
        for slot in self.slots:
            if slot.handle is not None:
                ray.kill(slot.handle, no_restart=True)
                slot.handle = None
            slot.refs.clear()
        if self.evaluator is not None:
            ray.kill(self.evaluator, no_restart=True)
            self.evaluator = None

    def _shutdown(self) -> None:
        """Kill every actor of this run; shut Ray down when this run started it."""
        if not ray.is_initialized():
            return
        self._stop_actors()
        if self.service is not None:
            ray.kill(self.service, no_restart=True)
            self.service = None
        if self._owns_ray:
            ray.shutdown()
            self._owns_ray = False
