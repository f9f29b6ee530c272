"""The gymnasium environment ``looking/LookAt-v0`` and :func:`make_env`.

Observation: ``{"image": uint8 (N, H, W, 3), "target": float32 one-hot (S,)}``; N is 1
for the conventional camera. Action: ``Box(-1, 1, (4,))``, target velocities of the
camera bot's azimuth, elevation, distance and yaw joints, scaled to
``EnvConfig.cambot_max_velocity``. Reward: always 0; the learned reward of the paper is
computed by the learner from the predictor (the environment has no external reward).
Episodes end by time limit only (``truncated=True`` after 60 steps by default).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from looking.config import CameraConfig, EnvConfig
from looking.env.frames import composite_frame
from looking.env.task import LookAtTask

ENV_ID = "looking/LookAt-v0"


class LookAtEnv(gymnasium.Env):
    """A camera bot looking at a Perlin-driven Shadow hand (paper section 3.1).

    Args:
        config: the environment configuration; keyword arguments build one instead
            (``gymnasium.make(ENV_ID, camera="conventional", occluder=True)``).
        render_mode: ``"rgb_array"`` makes :meth:`render` return a third-person view
            beside the agent's scales.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(self, config: EnvConfig | None = None, render_mode: str | None = None, **overrides: Any) -> None:
        config = config_from_kwargs(config, **overrides)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode={render_mode!r} is not supported; allowed None or 'rgb_array'")
        self.config = config
        self.render_mode = render_mode
        self.task = LookAtTask(config)
        n, res = config.camera.scales, config.camera.resolution
        num_targets = len(config.target_sensors)
        self.observation_space = spaces.Dict(
            {
                "image": spaces.Box(0, 255, shape=(n, res, res, 3), dtype=np.uint8),
                "target": spaces.Box(0.0, 1.0, shape=(num_targets,), dtype=np.float32),
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self._steps = 0

    @property
    def max_episode_steps(self) -> int:
        """Agent steps before truncation."""
        return self.config.steps_per_episode

    #: False: observations carry no image (``None``), for a caller that renders views of its
    #: own from this world's physics (:mod:`looking.evaluation.still_rows`).
    render_observation = True

    def _observation(self) -> dict[str, np.ndarray]:
        target = np.zeros(len(self.config.target_sensors), dtype=np.float32)
        target[self.task.target_index] = 1.0
        return {"image": self.task.render_agent() if self.render_observation else None, "target": target}

    def _readings(self) -> dict[str, Any]:
        true = self.task.sensor_values()
        noisy = self.task.noise(true, self.np_random)
        return self.task.info(noisy, true)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start an episode. ``options={"target_index": i}`` fixes the target sensor;
        ``"reset_ranges"``: the camera bot's four reset ranges for this episode (the reset
        curriculum, :mod:`looking.env.reset`); ``"hide_occluder": True``: the board is drawn,
        then moved out of the scene (the same episode without it)."""
        super().reset(seed=seed)
        options = options or {}
        self.task.reset(
            self.np_random,
            target_index=options.get("target_index"),
            reset_ranges=options.get("reset_ranges"),
            hide_occluder=bool(options.get("hide_occluder", False)),
        )
        self._steps = 0
        return self._observation(), self._readings()

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Move the camera bot for one control period; reward is 0 (see module doc)."""
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (4,):
            raise ValueError(f"action must have shape (4,), got {action.shape}")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action must be finite, got {action}")
        self.task.step(action)
        self._steps += 1
        truncated = self._steps >= self.max_episode_steps
        return self._observation(), 0.0, False, truncated, self._readings()

    def render(self) -> np.ndarray | None:
        """Third-person view with the agent's scales below it, (H, W, 3) uint8."""
        if self.render_mode != "rgb_array":
            return None
        return composite_frame(self.task.render_overview(), self.task.render_agent())

    def close(self) -> None:
        """Free rendering resources."""
        self.task.close()


def config_from_kwargs(config: EnvConfig | None = None, **overrides: Any) -> EnvConfig:
    """The EnvConfig that ``gymnasium.make(ENV_ID, **kwargs)`` asks for: ``config`` (default
    ``EnvConfig()``) with EnvConfig fields replaced; ``camera`` may be a kind's name."""
    if config is None:
        camera = overrides.pop("camera", None)
        if isinstance(camera, str):
            camera = CameraConfig(kind=camera)  # type: ignore[arg-type]
        return EnvConfig(camera=camera or CameraConfig(), **overrides)
    return config.replace(**overrides) if overrides else config


def make_env(config: EnvConfig | None = None, **kwargs: Any) -> LookAtEnv:
    """Build the environment from a config (no gymnasium wrappers added)."""
    return LookAtEnv(config=config, **kwargs)


def register() -> None:
    """Register ``looking/LookAt-v0`` with gymnasium (idempotent)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="looking.env.gym:LookAtEnv",
            vector_entry_point="looking.env.vector:make_vec_entry_point",
            disable_env_checker=False,
        )


register()
