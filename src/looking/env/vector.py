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

from typing import Literal

from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv

from looking.config import EnvConfig
from looking.env.gym import LookAtEnv

BACKENDS: tuple[str, ...] = ("mujoco", "warp")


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
        raise ValueError(f"backend={backend!r} is not supported; allowed {BACKENDS}")
    if not isinstance(num_worlds, int) or num_worlds < 1:
        raise ValueError(f"num_worlds={num_worlds!r} must be a positive integer")
    if backend == "warp":
        from looking.env.warp_backend import WarpVecEnv  # imports warp: only when asked for

        return WarpVecEnv(config, num_worlds, device=device)
    if device != "cpu":
        raise ValueError(f"the mujoco backend runs on the CPU; device={device!r} needs backend='warp'")
    return SyncVectorEnv([lambda: LookAtEnv(config) for _ in range(num_worlds)], autoreset_mode=AutoresetMode.NEXT_STEP)
