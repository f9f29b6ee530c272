"""``looking bench actors``: env steps/s with 1 and 2 Ray actors pushing into one replay
service, the learner paused, in one run (rounds alternate 1, 2, 1, 2, ... against drift).

Actors are the training run's own :class:`~looking.training.distributed.ActorWorker` with the
preset's environment and agent network, each with ``CALLS_IN_FLIGHT`` calls queued as in
training. Also reported: the share of acting time spent inside Ray calls (pushing
episodes), the goal being under 5 %.
"""

from __future__ import annotations

import dataclasses
import os
import time
from typing import Any

import numpy as np
import ray

from looking.presets import PRESETS
from looking.training.distributed import CALLS_IN_FLIGHT, ActorWorker, init_ray, start_replay_service


def _measure(workers: list[Any], weights: Any, seconds: float, episodes_per_push: int) -> dict[str, float]:
    """Keep every worker busy for ``seconds``; steps/s counts calls that finished inside."""
    owner: dict[Any, Any] = {}

    def launch(w: Any) -> None:
        owner[w.collect.remote(episodes_per_push, weights)] = w

    for w in workers:
        for _ in range(CALLS_IN_FLIGHT):
            launch(w)
    # Start the clock at the first result, so that no worker's start-up is timed.
    (ref,), _ = ray.wait(list(owner), num_returns=1)
    launch(owner.pop(ref))
    t0 = time.perf_counter()
    steps, acting, ray_s = 0, 0.0, 0.0
    while (left := seconds - (time.perf_counter() - t0)) > 0:
        ready, _ = ray.wait(list(owner), num_returns=1, timeout=left)  # blocks: the driver takes no core
        for ref in ready:
            out = ray.get(ref)
            steps += out["stats"]["steps"]
            acting += out["stats"]["acting_s"]
            ray_s += out["stats"]["ray_s"]
            launch(owner.pop(ref))
    elapsed = time.perf_counter() - t0
    ray.get(list(owner))  # let the calls in flight end, uncounted
    return {"steps_per_s": steps / elapsed, "steps": steps, "seconds": elapsed, "ray_overhead_fraction": ray_s / max(acting, 1e-9)}


def _measure_sampling(service: Any, batch_size: int, calls: int = 30) -> dict[str, float]:
    """Round trips of ``sample`` from the service to this process, one and two in flight."""
    batch, _ = ray.get(service.sample.remote(batch_size))
    nbytes = sum(a.nbytes for a in (batch.frames, batch.sensors, batch.actions, batch.target, batch.version))
    t0 = time.perf_counter()
    for _ in range(calls):
        ray.get(service.sample.remote(batch_size))
    serial = (time.perf_counter() - t0) / calls
    t0 = time.perf_counter()
    pending = [service.sample.remote(batch_size) for _ in range(2)]
    for _ in range(calls):
        ray.get(pending.pop(0))
        pending.append(service.sample.remote(batch_size))
    ray.get(pending)
    pipelined = (time.perf_counter() - t0) / calls
    return {
        "batch_size": batch_size,
        "batch_mb": nbytes / 1e6,
        "ms_per_batch_serial": 1e3 * serial,
        "ms_per_batch_two_in_flight": 1e3 * pipelined,
        "batches_per_s_two_in_flight": 1.0 / pipelined,
        "mb_per_s_two_in_flight": nbytes / 1e6 / pipelined,
    }


def run(seconds: float = 20.0, rounds: int = 2, preset: str = "cpu-small", episodes_per_push: int = 1, seed: int = 0) -> dict[str, Any]:
    """Measure 1 against 2 actors; returns JSON-ready results with their ratio."""
    cfg = dataclasses.replace(PRESETS[preset], episodes_per_push=episodes_per_push)
    owns = init_ray(None, num_cpus=max(2, os.cpu_count() or 1))
    try:
        probe = ActorWorker(cfg, seed)  # shapes and the GL renderer, in this process
        frame_shape = probe.envs[0].observation_space["image"].shape
        renderer = probe.gl_renderer()
        weights = ray.put((0, {k: v.clone() for k, v in probe.agent.state_dict().items()}))
        for env in probe.envs:
            env.close()
        del probe
        service = start_replay_service(cfg, frame_shape, capacity=20_000, limited=False, seed=seed)  # learner paused: no limiter
        workers = [ray.remote(ActorWorker).options(num_cpus=1).remote(cfg, seed + 1 + i, service) for i in range(2)]
        ray.get([w.pid.remote() for w in workers])
        results: dict[int, list[dict[str, float]]] = {1: [], 2: []}
        for _ in range(rounds):
            for n in (1, 2):
                results[n].append(_measure(workers[:n], weights, seconds, episodes_per_push))
        sample = _measure_sampling(service, batch_size=256)
        one = float(np.mean([m["steps_per_s"] for m in results[1]]))
        two = float(np.mean([m["steps_per_s"] for m in results[2]]))
        overhead = float(np.mean([m["ray_overhead_fraction"] for n in (1, 2) for m in results[n]]))
        for w in workers:
            ray.kill(w)
        ray.kill(service)
        return {
            "preset": preset,
            "camera": cfg.env.camera.kind,
            "episode_steps": cfg.env.steps_per_episode,
            "episodes_per_push": episodes_per_push,
            "gl_renderer": renderer,
            "cpus": os.cpu_count(),
            "seconds_per_measurement": seconds,
            "rounds": rounds,
            "steps_per_s_1_actor": one,
            "steps_per_s_2_actors": two,
            "ratio_2_over_1": two / one,
            "ray_overhead_fraction": overhead,
            "replay_service_sampling": sample,
            "measurements": {str(n): v for n, v in results.items()},
        }
    finally:
        if owns:
            ray.shutdown()
