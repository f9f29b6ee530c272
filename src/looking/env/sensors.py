"""Named sensor registry (bounds, units) of the watched subject, and the sensor-noise corruptor.

Each subject (:mod:`looking.env.subjects`) builds its own registry: the Shadow hand's names
its joint angles, its 92 touch pads and its fingertip sums, with the paper's five targets as
aliases (:func:`looking.env.subjects.shadow_hand.hand_registry`); any other subject names
its joints ``joint:<J>``. ``looking sensors [--env.subject NAME]`` prints the full list.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np

from looking.errors import ConfigError


@dataclass(frozen=True)
class SensorSpec:
    """One named scalar sensor: which model sensors it sums, its bounds and where it is."""

    name: str
    """Registry name (an alias when it is one of the paper's targets)."""
    kind: str
    """``joint`` (angle) or ``touch`` (contact force)."""
    sensor_ids: tuple[int, ...]
    """Model sensor ids whose readings are summed."""
    bounds: tuple[float, float]
    """(s_min, s_max); readings are clamped to it."""
    units: str
    """``rad`` or ``N``."""
    joint_id: int
    """For a joint sensor, the joint (its anchor is the sensor's location); else -1."""
    site_ids: tuple[int, ...]
    """For a touch sensor, its sites (their mean is the sensor's location); else ()."""
    description: str
    """What the sensor reads, in words."""


def add_aliases(registry: dict[str, SensorSpec], aliases: dict[str, str]) -> dict[str, SensorSpec]:
    """``registry`` with each alias (alias -> registry name) added as a spec of its own,
    its description naming what it stands for; returns the same dict."""
    for alias, target in aliases.items():
        base = registry[target]
        registry[alias] = replace(base, name=alias, description=f"{base.description} ({target})")
    return registry


def build_registry(model: mujoco.MjModel, subject: Any) -> dict[str, SensorSpec]:
    """Every nameable sensor of ``subject`` (a :class:`~looking.env.subjects.Subject`) in the
    compiled scene ``model``, aliases included."""
    return subject.registry(model, subject)


def resolve(registry: dict[str, SensorSpec], names: tuple[str, ...]) -> list[SensorSpec]:
    """The specs for ``names``; unknown names raise a ConfigError listing some that exist."""
    unknown = [n for n in names if n not in registry]
    if unknown:
        plain = [n for n in registry if ":" not in n]  # aliases first, then a few registry names
        rest = [n for n in registry if ":" in n]
        shown = plain + rest[: max(0, 8 - len(plain))]
        examples = ", ".join(shown) + (", ..." if len(shown) < len(registry) else "")
        raise ConfigError(
            f"EnvConfig.target_sensors has unknown sensor name(s) {unknown}; known names are {examples} "
            "(run `looking sensors` for the full list)"
        )
    return [registry[n] for n in names]


class SensorReader:
    """Reads a fixed list of sensors from MjData as one clamped vector."""

    def __init__(self, specs: list[SensorSpec], model: mujoco.MjModel) -> None:
        self.specs = specs
        self.bounds = np.array([s.bounds for s in specs], dtype=np.float64)
        self._adr = [np.array([model.sensor_adr[i] for i in s.sensor_ids]) for s in specs]

    def read(self, data: mujoco.MjData) -> np.ndarray:
        """(S,) float64 readings, each summed over its model sensors and clamped to bounds."""
        raw = np.array([data.sensordata[a].sum() for a in self._adr])
        return np.clip(raw, self.bounds[:, 0], self.bounds[:, 1])

    def locations(self, data: mujoco.MjData) -> np.ndarray:
        """(S, 3) world location of each sensor: joint anchor, or mean of its touch sites."""
        out = np.empty((len(self.specs), 3))
        for k, s in enumerate(self.specs):
            out[k] = data.xanchor[s.joint_id] if s.joint_id >= 0 else data.site_xpos[list(s.site_ids)].mean(axis=0)
        return out


class SensorNoise:
    """Gaussian sensor noise of paper section 4.3, kept apart from the sensors themselves.

    sigma_i = alpha * (s_max_i - s_min_i) / 2; the noisy reading is clamped to the range.
    """

    def __init__(self, bounds: np.ndarray, alpha: float) -> None:
        self.bounds = np.asarray(bounds, dtype=np.float64)
        self.alpha = float(alpha)
        self.sigma = self.alpha * (self.bounds[:, 1] - self.bounds[:, 0]) / 2.0

    def __call__(self, values: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Corrupt (S,) readings; returns a new array (the input is untouched)."""
        if self.alpha == 0.0:
            return np.array(values, dtype=np.float64)
        noisy = values + rng.normal(size=values.shape) * self.sigma
        return np.clip(noisy, self.bounds[:, 0], self.bounds[:, 1])
