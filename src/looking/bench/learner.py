"""``looking bench learner``: learner updates/s of a preset's update and its variants, in one run.

"update" is the preset's own update (each torso once per batch, channels-last convolutions,
O(K) projections); "bf16" adds bf16 autocast of the networks (``RunConfig.precision``), which
pays where the hardware has bf16 units; "relabel" is the update with
``AgentConfig.relabel_targets`` (``relabel_cost``: the time ratio against "update"); the
"ema" twin is "update" with (or, where the preset keeps one, without) the evaluation-only
weight average (``ema_cost``: with over without); "predictor_only" is the update of an agent
that cannot learn (the Random and Geometric rows); ``shift_*_ms`` time the random shift's two
ways to the crops. All see the same batches (random frames: speed does not depend on content)
and are timed in alternating blocks so machine noise hits them alike.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from looking.config import CameraConfig, RunConfig
from looking.learner import Learner
from looking.presets import PRESETS
from looking.replay import Episode, Replay


def _replay_for(cfg: RunConfig, seed: int) -> Replay:
    env = cfg.env
    shape = (env.camera.scales, env.camera.resolution, env.camera.resolution, 3)
    s = len(env.target_sensors)
    rng = np.random.default_rng(seed)
    replay = Replay(20 * 61, shape, s, cfg.agent.n_step, seed=seed)
    for _ in range(20):
        replay.add_episode(
            Episode(
                frames=rng.integers(0, 256, (61, *shape), dtype=np.uint8),
                sensors=rng.random((61, s), dtype=np.float32),
                actions=rng.uniform(-1, 1, (60, 4)).astype(np.float32),
                target=int(rng.integers(s)),
            )
        )
    return replay


def _bounds(num: int) -> np.ndarray:
    return np.tile(np.array([[0.0, 1.0]]), (num, 1))


def _shift_ms(cfg: RunConfig, batch: Any, dev: torch.device, repeats: int = 5) -> dict[str, float]:
    """Milliseconds per batch of the predictor's random shift, each way to the crops."""
    from looking.augment import crop_by_gather, crop_by_slices

    pad = max(cfg.predictor.augment_shift, 1)
    frames = torch.as_tensor(batch.frames).to(dev)
    offsets = torch.randint(0, 2 * pad + 1, (frames.shape[0], 2))
    out = {}
    for name, crop, off in (("shift_slices_ms", crop_by_slices, offsets), ("shift_gather_ms", crop_by_gather, offsets.to(dev))):
        crop(frames, off, pad)

        def crops(crop: Any = crop, off: torch.Tensor = off) -> None:
            for _ in range(repeats):
                crop(frames, off, pad)

        out[name] = 1e3 * _seconds(crops, dev) / repeats
    return out


def _seconds(work: Callable[[], None], dev: torch.device) -> float:
    """Wall seconds of ``work()``, with the device's queue drained before and after (CUDA
    runs asynchronously: without it the clock would time the launches, not the work)."""
    if dev.type == "cuda":
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    work()
    if dev.type == "cuda":
        torch.cuda.synchronize()
    return time.perf_counter() - t0


def run(
    batch_size: int = 256,
    updates: int = 6,
    block: int = 2,
    device: str = "auto",
    seed: int = 0,
    preset: str = "paper",
    compile: bool = False,
) -> dict[str, Any]:
    """Measure the preset's update and its variants (and torch.compile's) in updates/s for both cameras."""
    dev = torch.device("cuda" if device == "auto" and torch.cuda.is_available() else ("cpu" if device == "auto" else device))
    base = PRESETS[preset]
    result: dict[str, Any] = {
        "device": str(dev),
        "batch_size": batch_size,
        "n_step": base.agent.n_step,
        "torch_threads": torch.get_num_threads(),
    }
    for kind in ("conventional", "foveal"):
        cfg = dataclasses.replace(base, env=dataclasses.replace(base.env, camera=CameraConfig(kind=kind)))
        replay = _replay_for(cfg, seed)
        torch.manual_seed(seed)
        bounds = _bounds(len(cfg.env.target_sensors))
        learners = {"update": Learner(cfg, bounds, dev), "bf16": Learner(dataclasses.replace(cfg, precision="bf16"), bounds, dev)}
        learners["relabel"] = Learner(dataclasses.replace(cfg, agent=dataclasses.replace(cfg.agent, relabel_targets=True)), bounds, dev)
        # the evaluation-only weight average: "update" is the preset's own, so one twin that
        # differs from it only in keeping the average (cpu-demo's rate) or not suffices
        if cfg.agent.eval_ema_rate is not None:
            ema_on, ema_off, twin, twin_rate = "update", "ema_off", "ema_off", None
        else:
            ema_on, ema_off, twin, twin_rate = "ema_on", "update", "ema_on", 4e-4
        learners[twin] = Learner(dataclasses.replace(cfg, agent=dataclasses.replace(cfg.agent, eval_ema_rate=twin_rate)), bounds, dev)
        # the update of the Random and Geometric baselines (agent rates 0: the predictor's alone)
        still_cfg = dataclasses.replace(cfg, agent=dataclasses.replace(cfg.agent, policy_lr=0.0, critic_lr=0.0))
        learners["predictor_only"] = Learner(still_cfg, bounds, dev)
        if compile:
            learners["compiled"] = Learner(dataclasses.replace(cfg, compile=True), bounds, dev)
        batches = [replay.sample(batch_size) for _ in range(block)]
        elapsed = {name: 0.0 for name in learners}
        warmup = {}
        for name, learner in learners.items():  # warm-up (allocations, kernel selection, compiling)
            t0 = time.perf_counter()
            learner.step(batches[0])
            learner.step(batches[-1])
            warmup[name] = time.perf_counter() - t0
        done = 0
        while done < updates:
            for name, learner in learners.items():

                def block_of_updates(learner: Learner = learner, batches: list[Any] = batches) -> None:
                    for b in batches:
                        learner.step(b)

                elapsed[name] += _seconds(block_of_updates, dev)
            done += block
        rate = done / elapsed["update"]
        result[kind] = {
            "updates_per_s": rate,
            "bf16_updates_per_s": done / elapsed["bf16"],
            "bf16_speedup": elapsed["update"] / elapsed["bf16"],
            # target relabelling's cost: the heads on S copies of each transition
            "relabel_updates_per_s": done / elapsed["relabel"],
            "relabel_cost": elapsed["relabel"] / elapsed["update"],
            # the weight average's cost: one in-place lerp over the agent's parameters per update
            "ema_updates_per_s": done / elapsed[ema_on],
            "ema_cost": elapsed[ema_on] / elapsed[ema_off],
            "predictor_only_updates_per_s": done / elapsed["predictor_only"],
            **_shift_ms(cfg, batches[0], dev),
        }
        if compile:
            compiled = done / elapsed["compiled"]
            result[kind].update(compiled_updates_per_s=compiled, compiled_speedup=compiled / rate, compile_warmup_s=warmup["compiled"])
    result["updates_per_s"] = result["foveal"]["updates_per_s"]
    return result
