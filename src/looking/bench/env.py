"""``looking bench env``: environment steps per second, all variants in one run.

Variants, each stepping the same simulated time with the same seeded random actions:

- ``foveal`` / ``conventional``: the real environment (render + sensors + info).
- ``physics``: the same task stepped without rendering or reading anything.
- ``naive``: a foveal environment as one would first write it: the hand model's own
  visual settings (shadow maps, multisampling, smooth meshes) and one default
  ``mujoco.Renderer`` call per scale per step.

Ratios are what to compare across machines; absolute rates depend on the machine
and on what else it is running.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from looking.config import CameraConfig, EnvConfig
from looking.env.camera import gl_renderer_string
from looking.env.gym import LookAtEnv
from looking.env.task import LookAtTask


class NaiveFovealTask(LookAtTask):
    """The baseline: default-quality scene, one ``mujoco.Renderer`` render per scale."""

    def __init__(self, cfg: EnvConfig) -> None:
        super().__init__(cfg, fast_rendering=False)
        res = cfg.camera.resolution
        self._naive = mujoco.Renderer(self.model, res, res)
        self._fovs = cfg.camera.scale_fovs_deg()

    def render_agent(self, out: np.ndarray | None = None) -> np.ndarray:
        images = []
        for fov in self._fovs:
            self.model.cam_fovy[self.ids.camera] = fov
            self._naive.update_scene(self.data, camera=self.ids.camera)
            images.append(self._naive.render())
        self.model.cam_fovy[self.ids.camera] = self._fovs[0]
        return np.stack(images)

    def close(self) -> None:
        self._naive.close()
        super().close()


class _Timer:
    """Steps one variant in blocks, accumulating time; resets are not timed."""

    def __init__(self, step: Callable[[np.ndarray], object], reset: Callable[[int], object], episode_steps: int, seed: int) -> None:
        self.step, self.reset, self.episode_steps = step, reset, episode_steps
        self.rng = np.random.default_rng(seed)
        self.seed, self.elapsed, self.steps, self.in_episode = seed, 0.0, 0, 0
        self.reset(seed)
        self.step(self.rng.uniform(-1, 1, 4))  # warm caches and the GL pipeline

    def block(self, n: int) -> None:
        for _ in range(n):
            if self.in_episode >= self.episode_steps - 1:
                self.seed += 1
                self.reset(self.seed)
                self.in_episode = 0
            action = self.rng.uniform(-1, 1, 4)
            t0 = time.perf_counter()
            self.step(action)
            self.elapsed += time.perf_counter() - t0
            self.steps += 1
            self.in_episode += 1

    @property
    def rate(self) -> float:
        return self.steps / self.elapsed


def _env_timer(env: LookAtEnv, seed: int) -> _Timer:
    return _Timer(env.step, lambda s: env.reset(seed=s), env.max_episode_steps, seed)


def _physics_timer(task: LookAtTask, seed: int) -> _Timer:
    return _Timer(task.step, lambda s: task.reset(np.random.default_rng(s)), task.cfg.steps_per_episode, seed)


def run(steps: int = 240, naive_steps: int = 30, seed: int = 0, block: int = 10) -> dict[str, Any]:
    """Measure every variant; returns the JSON-ready result.

    Foveal, conventional and physics-only are interleaved in blocks of ``block`` steps
    so that a shared, noisy machine slows them alike; the slow naive variant runs after.
    """
    foveal_cfg = EnvConfig(camera=CameraConfig(kind="foveal"))
    conv_cfg = EnvConfig(camera=CameraConfig(kind="conventional"))
    foveal, conventional = LookAtEnv(foveal_cfg), LookAtEnv(conv_cfg)
    physics_task = LookAtTask(foveal_cfg)
    timers = {
        "foveal": _env_timer(foveal, seed),
        "conventional": _env_timer(conventional, seed),
        "physics": _physics_timer(physics_task, seed),
    }
    done = 0
    while done < steps:
        n = min(block, steps - done)
        for timer in timers.values():
            timer.block(n)
        done += n
    result: dict[str, Any] = {f"{name}_steps_per_s": t.rate for name, t in timers.items()}
    result["gl_renderer"] = gl_renderer_string()
    mj_steps = foveal.task.controls_per_step * foveal.task.substeps_per_control
    for e in (foveal, conventional):
        e.close()
    physics_task.close()
    naive = LookAtEnv(foveal_cfg)
    naive.task.close()
    naive.task = NaiveFovealTask(foveal_cfg)
    naive_timer = _env_timer(naive, seed)
    naive_timer.block(naive_steps)
    result["naive_steps_per_s"] = naive_timer.rate
    naive.close()
    result["foveal_over_physics"] = result["foveal_steps_per_s"] / result["physics_steps_per_s"]
    result["foveal_over_naive"] = result["foveal_steps_per_s"] / result["naive_steps_per_s"]
    result["conventional_over_physics"] = result["conventional_steps_per_s"] / result["physics_steps_per_s"]
    result["mj_steps_per_agent_step"] = mj_steps
    result["targets"] = {"foveal_over_physics": 0.5, "foveal_over_naive": 8.0}
    result["steps"] = steps
    result["naive_steps"] = naive_steps
    return result


def run_warp(num_worlds: int = 4, steps: int = 10, device: str = "cpu", camera: str = "foveal", seed: int = 0) -> dict[str, Any]:
    """``looking bench env --backend warp``: the batched environment on one device.

    Times ``steps`` vector steps of ``num_worlds`` worlds (random actions, resets untimed),
    the physics alone over the same simulated time (the hand driver and ``mujoco_warp``
    steps, no rendering or readings), and rendering alone; the first reset, which compiles
    warp's kernels when they are not cached, is reported separately.
    """
    import torch

    from looking.env.warp_backend import WarpVecEnv

    cfg = EnvConfig(camera=CameraConfig(kind=camera))  # type: ignore[arg-type]
    t0 = time.perf_counter()
    env = WarpVecEnv(cfg, num_worlds, device=device, seed=seed)
    env.reset(seed=seed)
    first_reset_s = time.perf_counter() - t0
    sync = (lambda: torch.cuda.synchronize(env.device)) if env.device.type == "cuda" else (lambda: None)
    gen = torch.Generator(device=env.device).manual_seed(seed)
    episode = env.max_episode_steps

    def timed(fn: Callable[[], object], n: int) -> float:
        total = 0.0
        for _ in range(n):
            if env.step_count >= episode - 1:
                env.reset()
            sync()
            t = time.perf_counter()
            fn()
            sync()
            total += time.perf_counter() - t
        return total

    def env_step() -> None:
        env.step(torch.rand((num_worlds, 4), generator=gen, device=env.device) * 2 - 1)

    def physics_step() -> None:
        env.simulate_control_period()
        env.step_count += 1

    env_step()  # warm
    env_s = timed(env_step, steps)
    physics_s = timed(physics_step, steps)
    render_s = timed(env.render_agent, steps)
    return {
        "backend": "warp",
        "device": str(env.device),
        "device_name": torch.cuda.get_device_name(env.device) if env.device.type == "cuda" else "cpu (warp's CPU device)",
        "renderer": "mujoco_warp ray tracer",
        "camera": camera,
        "num_worlds": num_worlds,
        "steps": steps,
        "agent_steps_per_s": num_worlds * steps / env_s,
        "physics_steps_per_s": num_worlds * steps / physics_s,
        "render_share": render_s / env_s,
        "env_over_physics": physics_s / env_s,
        "mj_steps_per_agent_step": env.controls_per_step * env.substeps_per_control,
        "first_reset_s": first_reset_s,
        "cuda_graphs": bool(env._graphs),
        "targets": {"agent_steps_per_s (foveal, H100, N >= 2048)": 20_000},
    }
