"""``looking.make_vec_env``: many worlds behind gymnasium's vector API, on either backend.

- ``backend="mujoco"``: a :class:`gymnasium.vector.SyncVectorEnv` of today's
  :class:`looking.env.gym.LookAtEnv` (C MuJoCo, OpenGL cameras), numpy arrays, one world
  after another on the host; ``reset(seed=s)`` seeds world i with ``s + i``.
- ``backend="warp"``: :class:`looking.env.warp_backend.WarpVecEnv`, every world in one
  MuJoCo Warp data object on ``device``, torch tensors that stay there; ``reset(seed=s)``
  seeds its one torch generator.

Both use the ``NEXT_STEP`` autoreset mode (``env.metadata["autoreset_mode"]``): the step
after a world's truncation resets it and returns its first observation with reward 0.
"""

from __future__ import annotations

from typing import Any, Literal

from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv

from looking.config import EnvConfig
from looking.env.gym import LookAtEnv, config_from_kwargs
from looking.errors import ConfigError

BACKENDS: tuple[str, ...] = ("mujoco", "warp")


def make_vec_entry_point(
    num_envs: int = 1,
    config: EnvConfig | None = None,
    backend: Literal["mujoco", "warp"] = "mujoco",
    device: str = "cpu",
    **overrides: Any,
) -> VectorEnv:
    """gymnasium's vector entry point of ``looking/LookAt-v0``:
    ``gymnasium.make_vec("looking/LookAt-v0", num_envs=N, vectorization_mode="vector_entry_point",
    backend="warp", device="cuda", camera="conventional")`` is :func:`make_vec_env` with the
    environment keywords of ``gymnasium.make``."""
    return make_vec_env(config_from_kwargs(config, **overrides), num_envs, backend=backend, device=device)


def make_vec_env(
    config: EnvConfig,
    num_worlds: int,
    backend: Literal["mujoco", "warp"] = "mujoco",
    device: str = "cpu",
) -> VectorEnv:
    """``num_worlds`` look-at worlds behind :class:`gymnasium.vector.VectorEnv`.

    Args:
        config: the environment of every world.
        num_worlds: how many worlds.
        backend: ``mujoco`` (CPU, numpy) or ``warp`` (one device, torch; needs the
            ``warp`` extra: ``pip install -e ".[warp]"``).
        device: ``cpu`` or ``cuda[:i]``; the mujoco backend runs on the CPU only.
    """
    if backend not in BACKENDS:
        raise ConfigError(f"backend={backend!r} is not supported; allowed {BACKENDS}")
    if not isinstance(num_worlds, int) or num_worlds < 1:
        raise ConfigError(f"num_worlds={num_worlds!r} must be a positive integer")
    if backend == "warp":
        from looking.env.warp_backend import WarpVecEnv  # imports warp: only when asked for

        return WarpVecEnv(config, num_worlds, device=device)
    if device != "cpu":
        raise ConfigError(f"the mujoco backend runs on the CPU; device={device!r} needs backend='warp'")
    return SyncVectorEnv([lambda: LookAtEnv(config) for _ in range(num_worlds)], autoreset_mode=AutoresetMode.NEXT_STEP)
