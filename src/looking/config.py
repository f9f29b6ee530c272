"""Typed configuration: the one place where defaults live.

Every field carries its help text in the docstring right under it (``tyro`` turns
these into ``--help``). Each dataclass validates itself in ``__post_init__`` and
raises :class:`ValueError` naming the field and its allowed range, so a bad
command line fails before anything is built or written.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal

#: The paper's five target sensors (section 4.1), by their registry names.
#: See :mod:`looking.env.sensors` for which model sensor or joint each one reads.
PAPER_TARGETS: tuple[str, ...] = (
    "little_finger_touch",
    "forefinger_root",
    "thumb_root",
    "wrist_flexion",
    "wrist_deviation",
)


def _check_range(obj: object, name: str, lo: float, hi: float, *, lo_open: bool = False) -> None:
    """Raise ValueError unless ``lo <(=) obj.name <= hi``; the message names the field."""
    value = getattr(obj, name)
    ok = (value > lo if lo_open else value >= lo) and value <= hi
    if not (isinstance(value, (int, float)) and math.isfinite(value) and ok):
        bracket = "(" if lo_open else "["
        raise ValueError(f"{type(obj).__name__}.{name}={value!r} is out of range; allowed {bracket}{lo}, {hi}]")


def _check_interval(obj: object, name: str, lo: float, hi: float) -> None:
    """Raise ValueError unless ``obj.name`` is a (min, max) pair with lo <= min <= max <= hi."""
    value = getattr(obj, name)
    if len(value) != 2 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in value) or not lo <= value[0] <= value[1] <= hi:
        raise ValueError(f"{type(obj).__name__}.{name}={tuple(value)!r} is invalid; expected (min, max) with {lo} <= min <= max <= {hi}")


@dataclass(frozen=True)
class CameraConfig:
    """The camera carried by the camera bot (paper section 3.2)."""

    kind: Literal["conventional", "foveal"] = "foveal"
    """``conventional``: one image; ``foveal``: ``num_scales`` co-located images whose
    fields of view halve from one scale to the next."""
    num_scales: int = 5
    """Number of scales N of the foveal camera (ignored for ``conventional``, which has 1)."""
    resolution: int = 21
    """Width and height in pixels of every scale's square image."""
    fov_deg: float = 90.0
    """Field of view of the widest scale, in degrees (scale k has ``fov_deg * 2**-k``)."""
    fovea_offset: float = 0.0
    """Horizontal shift of the narrow scales' centre within the wide view, in normalized
    image coordinates of the widest scale (-1 left edge, 1 right edge; paper figure 7)."""
    render_geometry: Literal["collision", "visual"] = "collision"
    """What the agent's camera draws: the hand's low-polygon collision capsules (fast on
    a CPU renderer) or its visual meshes (prettier, about 5x slower under llvmpipe)."""

    @property
    def scales(self) -> int:
        """Number of images per observation (1 for conventional)."""
        return self.num_scales if self.kind == "foveal" else 1

    def scale_fovs_deg(self) -> tuple[float, ...]:
        """Field of view of every scale, widest first, in degrees."""
        return tuple(self.fov_deg * 2.0**-k for k in range(self.scales))

    def __post_init__(self) -> None:
        if self.kind not in ("conventional", "foveal"):
            raise ValueError(f"CameraConfig.kind={self.kind!r} is invalid; allowed 'conventional' or 'foveal'")
        if self.render_geometry not in ("collision", "visual"):
            raise ValueError(f"CameraConfig.render_geometry={self.render_geometry!r} is invalid; allowed 'collision' or 'visual'")
        if not isinstance(self.num_scales, int) or not 1 <= self.num_scales <= 8:
            raise ValueError(f"CameraConfig.num_scales={self.num_scales!r} is out of range; allowed [1, 8]")
        if not isinstance(self.resolution, int) or not 1 <= self.resolution <= 512:
            raise ValueError(f"CameraConfig.resolution={self.resolution!r} is out of range; allowed [1, 512]")
        _check_range(self, "fov_deg", 0.0, 170.0, lo_open=True)
        _check_range(self, "fovea_offset", -1.0, 1.0)


@dataclass(frozen=True)
class EnvConfig:
    """The camera world (paper sections 3.1, 4.1, 4.3 and 4.7)."""

    camera: CameraConfig = field(default_factory=CameraConfig)
    """The camera bot's camera."""
    target_sensors: tuple[str, ...] = PAPER_TARGETS
    """Sensors the agent may be asked to serve, by registry name (``looking sensors``
    lists them); each episode picks one uniformly."""
    sensor_noise_alpha: float = 0.0
    """Sensor noise (paper 4.3): Gaussian with sigma = alpha * (s_max - s_min) / 2, then
    clamped to the sensor's range. 0 disables it."""
    episode_seconds: float = 12.0
    """Episode length in simulated seconds; the end is a time limit (truncation)."""
    control_dt: float = 0.2
    """Seconds between two agent actions (the agent's frame period)."""
    hand_control_dt: float = 0.02
    """Seconds between two updates of the hand's Perlin-noise position targets."""
    hand_keypoint_dt: float = 1.0
    """Seconds between the Perlin noise's random velocity keypoints."""
    hand_speed: float = 1.0
    """Each hand actuator's velocity range, in actuator ranges per second: keypoint
    velocities are drawn from U[-hand_speed, hand_speed] * (ctrl_max - ctrl_min)."""
    cambot_max_velocity: tuple[float, float, float, float] = (1.0, 0.6, 0.4, 1.0)
    """Joint velocity for action +1 (azimuth rad/s, elevation rad/s, distance m/s, yaw rad/s)."""
    cambot_time_constant: float = 0.5
    """Seconds for the camera bot's joints to reach 63% of a commanded velocity step (its inertia)."""
    cambot_deadband: float = 0.2
    """Fraction of the action range that static friction swallows: actions with
    |a| below it barely move the bot (the paper's Random baseline relies on its inertia)."""
    box_size_range: tuple[float, float] = (0.015, 0.035)
    """Half-extent range of the box prop along each axis, in metres."""
    occluder: bool = False
    """Add the randomized occluding board of paper section 4.7."""
    occluder_size_range: tuple[float, float] = (0.5, 1.0)
    """Height and width range of the occluder, in metres (paper: U[0.5, 1.0]; allowed
    within [0.05, 2.0], the floor being 2 m wide)."""
    occluder_distance_range: tuple[float, float] = (0.4, 0.6)
    """Distance range of the occluder from the hand, in metres (paper: U[0.4, 0.6])."""
    randomize_lighting: bool = True
    """Randomize light directions and intensities at every reset."""

    @property
    def steps_per_episode(self) -> int:
        """Agent steps per episode (60 with the paper's 12 s and 200 ms)."""
        return int(round(self.episode_seconds / self.control_dt))

    def __post_init__(self) -> None:
        if not isinstance(self.camera, CameraConfig):
            raise ValueError(f"EnvConfig.camera must be a CameraConfig, got {type(self.camera).__name__}")
        if isinstance(self.target_sensors, str) or len(self.target_sensors) == 0:
            raise ValueError(f"EnvConfig.target_sensors={self.target_sensors!r} is invalid; expected a non-empty tuple of sensor names")
        if len(set(self.target_sensors)) != len(self.target_sensors):
            raise ValueError(f"EnvConfig.target_sensors={self.target_sensors!r} has duplicates")
        object.__setattr__(self, "target_sensors", tuple(self.target_sensors))
        _check_range(self, "sensor_noise_alpha", 0.0, 10.0)
        _check_range(self, "control_dt", 0.0, 10.0, lo_open=True)
        _check_range(self, "episode_seconds", 0.0, 3600.0, lo_open=True)
        if self.episode_seconds < self.control_dt:
            raise ValueError(
                f"EnvConfig.episode_seconds={self.episode_seconds} is shorter than control_dt={self.control_dt}; allowed [control_dt, 3600]"
            )
        _check_range(self, "hand_control_dt", 0.0, self.control_dt, lo_open=True)
        _check_range(self, "hand_keypoint_dt", 0.0, 100.0, lo_open=True)
        _check_range(self, "hand_speed", 0.0, 100.0)
        if len(self.cambot_max_velocity) != 4 or not all(isinstance(v, (int, float)) and 0 < v <= 10 for v in self.cambot_max_velocity):
            raise ValueError(f"EnvConfig.cambot_max_velocity={self.cambot_max_velocity!r} is invalid; expected 4 values in (0, 10]")
        _check_range(self, "cambot_time_constant", 0.0, 100.0, lo_open=True)
        _check_range(self, "cambot_deadband", 0.0, 0.9)
        _check_interval(self, "box_size_range", 0.005, 0.1)
        _check_interval(self, "occluder_size_range", 0.05, 2.0)
        _check_interval(self, "occluder_distance_range", 0.2, 2.0)

    def replace(self, **changes: object) -> EnvConfig:
        """A copy with ``changes`` applied (validated again)."""
        return dataclasses.replace(self, **changes)
