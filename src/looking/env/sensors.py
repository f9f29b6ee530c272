"""Named registry of the hand's sensors, and the sensor-noise corruptor.

Registry names (``looking sensors`` prints the full list for the built model):

- ``joint:<J>`` for every joint-angle sensor of the model (``robot0:Sjp_<J>``), in
  radians, bounded by the joint's range.
- ``touch:<S>`` for every one of the 92 touch sensors (``robot0:TS_<S>``), in newtons,
  bounded by [0, TOUCH_MAX_N].
- ``tip_touch:<finger>`` for ``ff mf rf lf th``: the sum of that finger's distal
  segment touch sensors (``<finger>tip_*``, five pads each), bounded by [0, TOUCH_MAX_N].

The paper's five targets are aliases (the OpenAI model numbers Shadow's joints from
the tip, J0 distal, so Shadow's J4..J1 are this model's J3..J0 for the fingers):

- ``little_finger_touch`` = ``tip_touch:lf``: the little fingertip is what touches the
  box prop (paper 4.6), so we sum its five distal pads.
- ``forefinger_root`` = ``joint:FFJ2``: flexion of the forefinger's root (MCP) joint,
  the biggest visible motion of that finger (FFJ3 is its small sideways abduction).
- ``thumb_root`` = ``joint:THJ4``: rotation of the thumb's base, the root of its chain.
- ``wrist_flexion`` = ``joint:WRJ0``: range -40..28 degrees about the palm's x axis,
  Shadow's flexion/extension (WRJ1 in Shadow's numbering).
- ``wrist_deviation`` = ``joint:WRJ1``: range -28..8 degrees about the y axis,
  Shadow's radial/ulnar deviation (WRJ2 in Shadow's numbering).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from looking.errors import ConfigError

#: Upper bound of a touch reading, newtons. Readings are clamped to it. Measured over
#: 20 Perlin-driven episodes (docs/environment.md): fingertip sums are non-zero in
#: 8-24% of steps, with median 5 N and 99% of non-zero values below 37 N.
TOUCH_MAX_N = 40.0

#: The paper's targets, registry alias -> registry name.
ALIASES: dict[str, str] = {
    "little_finger_touch": "tip_touch:lf",
    "forefinger_root": "joint:FFJ2",
    "thumb_root": "joint:THJ4",
    "wrist_flexion": "joint:WRJ0",
    "wrist_deviation": "joint:WRJ1",
}

_FINGERS = ("ff", "mf", "rf", "lf", "th")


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


def _sensor_id(model: mujoco.MjModel, name: str) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)


def build_registry(model: mujoco.MjModel) -> dict[str, SensorSpec]:
    """Every nameable sensor of the hand in ``model``, aliases included."""
    reg: dict[str, SensorSpec] = {}
    for i in range(model.nsensor):
        full = model.sensor(i).name
        if model.sensor_type[i] == mujoco.mjtSensor.mjSENS_JOINTPOS and full.startswith("robot0:Sjp_"):
            joint = int(model.sensor_objid[i])
            short = full.removeprefix("robot0:Sjp_")
            lo, hi = (float(x) for x in model.jnt_range[joint])
            reg[f"joint:{short}"] = SensorSpec(
                f"joint:{short}", "joint", (i,), (lo, hi), "rad", joint, (), f"angle of joint {model.joint(joint).name}"
            )
        elif model.sensor_type[i] == mujoco.mjtSensor.mjSENS_TOUCH and full.startswith("robot0:TS_"):
            short = full.removeprefix("robot0:TS_")
            site = int(model.sensor_objid[i])
            reg[f"touch:{short}"] = SensorSpec(
                f"touch:{short}", "touch", (i,), (0.0, TOUCH_MAX_N), "N", -1, (site,), f"touch sensor {full}"
            )
    for finger in _FINGERS:
        pads = [s for s in reg.values() if s.kind == "touch" and s.name.startswith(f"touch:{finger}tip_")]
        if pads:
            name = f"tip_touch:{finger}"
            reg[name] = SensorSpec(
                name,
                "touch",
                tuple(i for p in pads for i in p.sensor_ids),
                (0.0, TOUCH_MAX_N),
                "N",
                -1,
                tuple(s for p in pads for s in p.site_ids),
                f"sum of the {len(pads)} touch pads of the {finger} fingertip",
            )
    for alias, target in ALIASES.items():
        base = reg[target]
        reg[alias] = SensorSpec(
            alias,
            base.kind,
            base.sensor_ids,
            base.bounds,
            base.units,
            base.joint_id,
            base.site_ids,
            f"{base.description} ({target})",
        )
    return reg


def resolve(registry: dict[str, SensorSpec], names: tuple[str, ...]) -> list[SensorSpec]:
    """The specs for ``names``; unknown names raise ValueError listing what exists."""
    unknown = [n for n in names if n not in registry]
    if unknown:
        examples = ", ".join(sorted(ALIASES)) + ", joint:<J>, touch:<pad>, tip_touch:<ff|mf|rf|lf|th>"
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
