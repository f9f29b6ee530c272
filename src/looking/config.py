"""Typed configuration: the one place where defaults live.

Every field carries its help text in the docstring right under it (``tyro`` turns
these into ``--help``): what it does, its unit and its range. Each dataclass validates
itself in ``__post_init__`` and raises :class:`~looking.errors.ConfigError` naming the
field and its allowed range, so a bad command line fails before anything is built or
written. The named starting points live in :mod:`looking.presets`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Annotated, Literal

import tyro

from looking.errors import ConfigError

#: The paper's five target sensors (section 4.1), by their registry names.
#: See :mod:`looking.env.sensors` for which model sensor or joint each one reads.
PAPER_TARGETS: tuple[str, ...] = (
    "little_finger_touch",
    "forefinger_root",
    "thumb_root",
    "wrist_flexion",
    "wrist_deviation",
)


#: Camera bot joint ranges in action order: azimuth, elevation (rad), distance (m), yaw (rad).
CAMBOT_RANGES: tuple[tuple[float, float], ...] = ((-math.pi, math.pi), (0.0, math.pi), (0.2, 2.0), (-math.pi, math.pi))
#: Names of the camera bot's joints, in action order.
CAMBOT_JOINT_NAMES: tuple[str, ...] = ("azimuth", "elevation", "distance", "yaw")
#: Default reset ranges: every joint's full range, except yaw within a quarter turn of the
#: hand, so that the hand is out of view about half the time (paper 4.1; measured in
#: docs/environment.md: any key body in view 56 %, the wrist 50 %).
CAMBOT_RESET_RANGES: tuple[tuple[float, float], ...] = (
    (-math.pi, math.pi),
    (0.0, math.pi),
    (0.2, 2.0),
    (-math.pi / 2, math.pi / 2),
)


def _check_range(obj: object, name: str, lo: float, hi: float, *, lo_open: bool = False) -> None:
    """Raise ConfigError unless ``lo <(=) obj.name <= hi``; the message names the field."""
    value = getattr(obj, name)
    ok = (value > lo if lo_open else value >= lo) and value <= hi
    if not (isinstance(value, (int, float)) and math.isfinite(value) and ok):
        bracket = "(" if lo_open else "["
        raise ConfigError(f"{type(obj).__name__}.{name}={value!r} is out of range; allowed {bracket}{lo}, {hi}]")


def _check_interval(obj: object, name: str, lo: float, hi: float) -> None:
    """Raise ConfigError unless ``obj.name`` is a (min, max) pair with lo <= min <= max <= hi."""
    value = getattr(obj, name)
    if len(value) != 2 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in value) or not lo <= value[0] <= value[1] <= hi:
        raise ConfigError(f"{type(obj).__name__}.{name}={tuple(value)!r} is invalid; expected (min, max) with {lo} <= min <= max <= {hi}")


def _check_count(obj: object, name: str, lo: int = 0) -> None:
    """Raise ConfigError unless ``obj.name`` is an integer (not a bool) >= ``lo``."""
    value = getattr(obj, name)
    if not isinstance(value, int) or isinstance(value, bool) or value < lo:
        raise ConfigError(f"{type(obj).__name__}.{name}={value!r} is out of range; allowed integers >= {lo}")


def linear_ramp(updates: int, start: int, until: int) -> float:
    """0 before learner update ``start``, 1 from ``until``, linear between (``until > start``):
    how far a schedule that follows the policy's learner update has moved (the reset
    curriculum's widening, the exploration noise's anneal)."""
    return min(1.0, max(0.0, (updates - start) / (until - start)))


def _check_shift(obj: object) -> None:
    """Raise ConfigError unless ``obj.augment_shift`` is an integer in [0, 8] pixels."""
    value = obj.augment_shift
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= 8:
        raise ConfigError(f"{type(obj).__name__}.augment_shift={value!r} is out of range; allowed integers in [0, 8] (pixels)")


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
            raise ConfigError(f"CameraConfig.kind={self.kind!r} is invalid; allowed 'conventional' or 'foveal'")
        if self.render_geometry not in ("collision", "visual"):
            raise ConfigError(f"CameraConfig.render_geometry={self.render_geometry!r} is invalid; allowed 'collision' or 'visual'")
        if not isinstance(self.num_scales, int) or not 1 <= self.num_scales <= 8:
            raise ConfigError(f"CameraConfig.num_scales={self.num_scales!r} is out of range; allowed [1, 8]")
        if not isinstance(self.resolution, int) or not 1 <= self.resolution <= 512:
            raise ConfigError(f"CameraConfig.resolution={self.resolution!r} is out of range; allowed [1, 512]")
        _check_range(self, "fov_deg", 0.0, 170.0, lo_open=True)
        _check_range(self, "fovea_offset", -1.0, 1.0)


@dataclass(frozen=True)
class EnvConfig:
    """The camera world (paper sections 3.1, 4.1, 4.3 and 4.7)."""

    camera: CameraConfig = field(default_factory=CameraConfig)
    """The camera bot's camera."""
    subject: str = "shadow_hand"
    """The watched body, by registered name (``looking subjects`` lists them): the paper's
    ``shadow_hand``, ``fetch_gripper`` or ``humanoid``. Fields named ``hand_*`` below (its
    driver's speed and control period) apply to whichever subject it is."""
    subject_mjcf: str | None = None
    """A user's subject instead: the path of any MJCF file. Its actuators are driven, its
    joints become sensors ``joint:<joint>``, free roots are held in place; needs
    ``subject_center_body``."""
    subject_center_body: str | None = None
    """With ``subject_mjcf``: the body the camera bot circles (it and its subtree stand for
    the subject in view)."""
    target_sensors: tuple[str, ...] = PAPER_TARGETS
    """Sensors the agent may be asked to serve, by registry name (``looking sensors``
    lists them); each episode picks one uniformly. The default is the paper's five, the
    hand's; on the command line another subject's default is its own targets
    (:func:`looking.env.subjects.with_default_targets`)."""
    sensor_noise_alpha: float = 0.0
    """Sensor noise (paper 4.3): Gaussian with sigma = alpha * (s_max - s_min) / 2, then
    clamped to the sensor's range. 0 disables it."""
    episode_seconds: float = 12.0
    """Episode length in simulated seconds; the end is a time limit (truncation)."""
    control_dt: float = 0.2
    """Seconds between two agent actions (the agent's frame period)."""
    hand_control_dt: float = 0.02
    """Seconds between two updates of the hand's Perlin-noise position targets."""
    physics_timestep: float | None = None
    """MuJoCo's integration step, s, in (0, 0.02]; must divide ``hand_control_dt``. None: the
    subject model's own (the hand's: 2 ms). Not given by the paper; 4 ms keeps an episode's wrist angles within
    0.016 rad of the 2 ms path (docs/benchmarks.md)."""
    hand_keypoint_dt: float = 1.0
    """Seconds between the Perlin noise's random velocity keypoints."""
    hand_speed: float = 1.0
    """Each hand actuator's velocity range, in actuator ranges per second: keypoint
    velocities are drawn from U[-hand_speed, hand_speed] * (ctrl_max - ctrl_min)."""
    cambot_max_velocity: tuple[float, float, float, float] = (1.0, 0.6, 0.4, 1.0)
    """Joint velocity for action +1 (azimuth rad/s, elevation rad/s, distance m/s, yaw rad/s)."""
    cambot_time_constant: float = 0.5
    """Seconds for the camera bot's joints to reach 63% of a commanded velocity step (its inertia)."""
    reset_azimuth: tuple[float, float] = CAMBOT_RESET_RANGES[0]
    """Reset range (min, max) of the camera bot's azimuth, rad, within [-pi, pi]."""
    reset_elevation: tuple[float, float] = CAMBOT_RESET_RANGES[1]
    """Reset range of the elevation, rad, within [0, pi] (pi/2 is straight above the hand)."""
    reset_distance: tuple[float, float] = CAMBOT_RESET_RANGES[2]
    """Reset range of the distance from the hand, m, within [0.2, 2]."""
    reset_yaw: tuple[float, float] = CAMBOT_RESET_RANGES[3]
    """Reset range of the yaw, rad, within [-pi, pi] (0 faces the hand). Default [-pi/2,
    pi/2]: the hand out of view about half the time (paper 4.1)."""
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
    camera_pose: tuple[float, float, float, float] | None = None
    """Fixed camera bot pose (azimuth, elevation, distance, yaw) used at every reset
    instead of a random one; with zero actions the camera then stays there (the Blind
    and Oracle baselines, and predictor-only experiments). None: random."""
    yaw_control: Literal["agent", "look_at_hand"] = "agent"
    """Who turns the camera's yaw: the agent, or (the Geometric baseline, paper 4.2.1) a
    controller that points the camera at the hand's current centre, computed from the
    hand's geometry, at reset and after every step (the agent's yaw action is ignored)."""

    @property
    def cambot_reset_ranges(self) -> tuple[tuple[float, float], ...]:
        """The four reset ranges in action order (azimuth, elevation, distance, yaw)."""
        return (self.reset_azimuth, self.reset_elevation, self.reset_distance, self.reset_yaw)

    @property
    def steps_per_episode(self) -> int:
        """Agent steps per episode (60 with the paper's 12 s and 200 ms)."""
        return int(round(self.episode_seconds / self.control_dt))

    def __post_init__(self) -> None:
        if not isinstance(self.camera, CameraConfig):
            raise ConfigError(f"EnvConfig.camera must be a CameraConfig, got {type(self.camera).__name__}")
        if isinstance(self.target_sensors, str) or len(self.target_sensors) == 0:
            raise ConfigError(f"EnvConfig.target_sensors={self.target_sensors!r} is invalid; expected a non-empty tuple of sensor names")
        if len(set(self.target_sensors)) != len(self.target_sensors):
            raise ConfigError(f"EnvConfig.target_sensors={self.target_sensors!r} has duplicates")
        object.__setattr__(self, "target_sensors", tuple(self.target_sensors))
        if (self.subject_mjcf is None) != (self.subject_center_body is None):
            raise ConfigError(
                "EnvConfig.subject_mjcf and subject_center_body go together: give --env.subject-mjcf PATH --env.subject-center-body NAME"
            )
        if not isinstance(self.subject, str) or not self.subject:
            raise ConfigError(f"EnvConfig.subject={self.subject!r} is invalid; expected a registered subject's name (`looking subjects`)")
        _check_range(self, "sensor_noise_alpha", 0.0, 10.0)
        _check_range(self, "control_dt", 0.0, 10.0, lo_open=True)
        _check_range(self, "episode_seconds", 0.0, 3600.0, lo_open=True)
        if self.episode_seconds < self.control_dt:
            raise ConfigError(
                f"EnvConfig.episode_seconds={self.episode_seconds} is shorter than control_dt={self.control_dt}; allowed [control_dt, 3600]"
            )
        _check_range(self, "hand_control_dt", 0.0, self.control_dt, lo_open=True)
        if self.physics_timestep is not None:
            _check_range(self, "physics_timestep", 0.0, 0.02, lo_open=True)
            ratio = self.hand_control_dt / self.physics_timestep
            if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio):
                raise ConfigError(
                    f"EnvConfig.physics_timestep={self.physics_timestep} does not divide hand_control_dt={self.hand_control_dt}; "
                    "allowed a step that fits a whole number of times into it (e.g. 0.002, 0.004, 0.005)"
                )
        _check_range(self, "hand_keypoint_dt", 0.0, 100.0, lo_open=True)
        _check_range(self, "hand_speed", 0.0, 100.0)
        if len(self.cambot_max_velocity) != 4 or not all(isinstance(v, (int, float)) and 0 < v <= 10 for v in self.cambot_max_velocity):
            raise ConfigError(f"EnvConfig.cambot_max_velocity={self.cambot_max_velocity!r} is invalid; expected 4 values in (0, 10]")
        _check_range(self, "cambot_time_constant", 0.0, 100.0, lo_open=True)
        for (lo, hi), name in zip(CAMBOT_RANGES, CAMBOT_JOINT_NAMES):
            _check_interval(self, f"reset_{name}", lo, hi)
        _check_interval(self, "box_size_range", 0.005, 0.1)
        _check_interval(self, "occluder_size_range", 0.05, 2.0)
        _check_interval(self, "occluder_distance_range", 0.2, 2.0)
        if self.yaw_control not in ("agent", "look_at_hand"):
            raise ConfigError(f"EnvConfig.yaw_control={self.yaw_control!r} is invalid; allowed 'agent' or 'look_at_hand'")
        if self.camera_pose is not None:
            if len(self.camera_pose) != 4:
                raise ConfigError(f"EnvConfig.camera_pose={self.camera_pose!r} must have 4 values (azimuth, elevation, distance, yaw)")
            for value, (lo, hi), name in zip(self.camera_pose, CAMBOT_RANGES, CAMBOT_JOINT_NAMES):
                if not lo <= value <= hi:
                    raise ConfigError(f"EnvConfig.camera_pose {name}={value} is out of range; allowed [{lo:.4g}, {hi:.4g}]")

    def replace(self, **changes: object) -> EnvConfig:
        """A copy with ``changes`` applied (validated again)."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class PredictorConfig:
    """The predictor: a multi-headed distributional GVF over the hand's sensors (paper 3.3)."""

    num_atoms: int = 51
    """Atoms of each sensor's return distribution."""
    half_life_s: float = 0.1
    """Half-life h of the predicted discounted sum; gamma_pred = 0.5 ** (control_dt / h)."""
    torso_channels: tuple[int, ...] = (16, 32, 32)
    """Channels of the IMPALA ResNet's groups."""
    mlp: tuple[int, ...] = (512, 512, 256)
    """Hidden sizes of the MLP after the torso."""
    learning_rate: float = 1e-4
    """Adam learning rate."""
    augment_shift: int = 0
    """Random shift of the predictor's training windows (DrQ), in pixels, integers in [0, 8]:
    each window is edge-padded and cropped back at one random offset for all its frames and
    scales. Learner only, never when acting or evaluating. 0: off (the paper's)."""

    def gamma_pred(self, control_dt: float) -> float:
        """The predictor's discount for a frame period ``control_dt`` (0.25 by default)."""
        return 0.5 ** (control_dt / self.half_life_s)

    def __post_init__(self) -> None:
        if not isinstance(self.num_atoms, int) or not 2 <= self.num_atoms <= 1001:
            raise ConfigError(f"PredictorConfig.num_atoms={self.num_atoms!r} is out of range; allowed [2, 1001]")
        _check_range(self, "half_life_s", 0.0, 1e6, lo_open=True)
        _check_range(self, "learning_rate", 0.0, 1.0)
        _check_shift(self)
        if not self.torso_channels or any(c < 1 for c in self.torso_channels) or any(h < 1 for h in self.mlp):
            raise ConfigError("PredictorConfig.torso_channels and mlp must be non-empty positive sizes")


@dataclass(frozen=True)
class AgentConfig:
    """The D4PG camera agent (paper 3.3.1 and 3.4)."""

    policy_mlp: tuple[int, ...] = (256, 256, 256)
    """Hidden sizes of the policy head."""
    critic_mlp: tuple[int, ...] = (512, 512, 256)
    """Hidden sizes of the critic head."""
    torso_channels: tuple[int, ...] = (16, 32, 32)
    """Channels of the shared IMPALA torso (trained by the critic loss only)."""
    num_atoms: int = 51
    """Atoms of the critic's return distribution."""
    gamma: float = 0.95
    """Critic discount (horizon about 20 steps = 4 s, enough to cross the workspace)."""
    n_step: int = 1
    """n of the critic's n-step return, in [1, 50]; each window costs n + 2 predictor passes.
    The paper does not say; Acme's D4PG uses 5."""
    reward_bound: float | None = None
    """Largest |reward| (nats); the learned reward -L is clipped to [-reward_bound, 0].
    None: 1.5 ln K, K the predictor's atoms (a uniform guess scores ln K)."""
    v_min: float | None = None
    """Lowest critic atom. None: -reward_bound * (1 + gamma + ... ) = -reward_bound / (1 - gamma)."""
    v_max: float = 0.0
    """Highest critic atom (rewards are never positive)."""
    sigma: float = 0.3
    """Std of the Gaussian exploration noise added to actions while training (none in evaluation)."""
    sigma_final: float | None = None
    """Std of the exploration noise from ``sigma_anneal_until_updates`` on, reached linearly
    from ``sigma`` after ``sigma_anneal_from_updates`` (by the learner update of the policy
    playing the episode, as the reset curriculum widens). None: ``sigma`` throughout (every
    preset: D4PG's constant noise)."""
    sigma_anneal_from_updates: int = 0
    """Learner update at which the noise starts to move from ``sigma`` to ``sigma_final``."""
    sigma_anneal_until_updates: int = 0
    """Learner update at which it reaches ``sigma_final`` (must exceed the start when annealing)."""
    epsilon: float = 0.0
    """Probability in [0, 1] that a training action is instead uniform in [-1, 1]^4: the
    epsilon-greedy exploration the paper names (section 4, no value given); set sigma = 0 for
    it alone. 0: off (Gaussian noise on every action, the inference our presets use)."""
    policy_lr: float = 1e-5
    """Adam learning rate of the policy head (0 freezes the policy: the Random baseline)."""
    critic_lr: float = 1e-4
    """Adam learning rate of the critic head and the shared torso."""
    target_tau: float = 0.005
    """Polyak factor of the policy and critic target networks (1 copies every update)."""
    grad_clip: float | None = 40.0
    """Clip each network's gradient norm to this (None: no clipping)."""
    augment_shift: int = 0
    """Random shift of the agent's (critic's and policy's) training windows, pixels in [0, 8],
    as ``PredictorConfig.augment_shift`` but drawn separately. 0: off (the paper's)."""
    relabel_targets: bool = False
    """Train critic and policy on every sampled transition once per target sensor, each copy
    with that sensor's one-hot and learned reward (as HER relabels goals). Not in the paper,
    which trains each transition for its episode's target only (False)."""
    reward_contrast: tuple[float, ...] = ()
    """Per-target factors c_i in (0, 100], one per ``EnvConfig.target_sensors``: critic and
    policy learn from r' = -ln K + c_i (r + ln K), clipped to [-reward_bound, 0]. Evaluation
    scores the unscaled L. Empty: 1 for every target (the paper's)."""
    preact_penalty: float = 1e-3
    """Weight of a penalty on the policy's squared pre-tanh outputs, in [0, 1000]; keeps DPG
    from saturating the tanh, where its gradient vanishes. Not in the paper."""
    eval_ema_rate: float | None = None
    """Rate in (0, 1] of an average of the agent's weights kept for evaluation only
    (ema <- ema + rate (agent - ema) after each update; about 1 / rate updates). It never acts
    or trains. ``looking evaluate`` judges it when kept. None: none kept (the paper's)."""

    def __post_init__(self) -> None:
        _check_range(self, "gamma", 0.0, 1.0)
        if self.gamma >= 1.0 and self.v_min is None:
            raise ConfigError("AgentConfig.gamma=1 needs an explicit v_min")
        if not isinstance(self.n_step, int) or not 1 <= self.n_step <= 50:
            raise ConfigError(f"AgentConfig.n_step={self.n_step!r} is out of range; allowed [1, 50]")
        if not isinstance(self.num_atoms, int) or not 2 <= self.num_atoms <= 1001:
            raise ConfigError(f"AgentConfig.num_atoms={self.num_atoms!r} is out of range; allowed [2, 1001]")
        _check_range(self, "sigma", 0.0, 10.0)
        _check_count(self, "sigma_anneal_from_updates")
        _check_count(self, "sigma_anneal_until_updates")
        if self.sigma_final is not None:
            _check_range(self, "sigma_final", 0.0, 10.0)
            if self.sigma_anneal_until_updates <= self.sigma_anneal_from_updates:
                raise ConfigError(
                    f"AgentConfig.sigma_anneal_until_updates={self.sigma_anneal_until_updates} must exceed "
                    f"sigma_anneal_from_updates={self.sigma_anneal_from_updates} when sigma_final is set"
                )
        _check_range(self, "epsilon", 0.0, 1.0)
        _check_range(self, "policy_lr", 0.0, 1.0)
        _check_range(self, "critic_lr", 0.0, 1.0)
        _check_range(self, "target_tau", 0.0, 1.0, lo_open=True)
        _check_range(self, "preact_penalty", 0.0, 1e3)
        if self.eval_ema_rate is not None:
            _check_range(self, "eval_ema_rate", 0.0, 1.0, lo_open=True)
        _check_shift(self)
        if self.reward_bound is not None:
            _check_range(self, "reward_bound", 0.0, 1e6, lo_open=True)
        if not isinstance(self.reward_contrast, tuple) or not all(
            isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) and 0 < c <= 100 for c in self.reward_contrast
        ):
            raise ConfigError(f"AgentConfig.reward_contrast={self.reward_contrast!r} is invalid; allowed a tuple of factors in (0, 100]")
        if self.grad_clip is not None:
            _check_range(self, "grad_clip", 0.0, 1e9, lo_open=True)
        if self.v_min is not None and not self.v_min < self.v_max:
            raise ConfigError(f"AgentConfig.v_min={self.v_min} must be below v_max={self.v_max}")

    def sigma_at(self, updates: int) -> float:
        """The exploration noise's std for an episode played by the policy of learner update
        ``updates``: ``sigma``, moved linearly to ``sigma_final`` between the anneal's two updates."""
        if self.sigma_final is None:
            return self.sigma
        w = linear_ramp(updates, self.sigma_anneal_from_updates, self.sigma_anneal_until_updates)
        return self.sigma + w * (self.sigma_final - self.sigma)


@dataclass(frozen=True)
class ReplayConfig:
    """The replay buffer and its rate limiter."""

    capacity: int = 1_000_000
    """Transitions (frames) kept; the oldest are overwritten."""
    batch_size: int = 256
    """Transitions per learner update."""
    samples_per_insert: float = 8.0
    """Sampled transitions per inserted transition that the limiter holds learning to."""
    min_size: int = 10_000
    """Transitions inserted before learning starts."""
    spi_tolerance: float = 2.0
    """How many batches the learner may run ahead of (or lag behind) the ratio before waiting."""

    def __post_init__(self) -> None:
        if not isinstance(self.capacity, int) or self.capacity < 100:
            raise ConfigError(f"ReplayConfig.capacity={self.capacity!r} is out of range; allowed >= 100")
        if not isinstance(self.batch_size, int) or not 1 <= self.batch_size <= 65536:
            raise ConfigError(f"ReplayConfig.batch_size={self.batch_size!r} is out of range; allowed [1, 65536]")
        _check_range(self, "samples_per_insert", 0.0, 1e6, lo_open=True)
        if not isinstance(self.min_size, int) or not 1 <= self.min_size <= self.capacity:
            raise ConfigError(f"ReplayConfig.min_size={self.min_size!r} is out of range; allowed [1, capacity={self.capacity}]")
        _check_range(self, "spi_tolerance", 0.0, 1e6)


#: ``cpu-demo``'s frontal reset ranges (azimuth, elevation, distance, yaw): the start of the
#: reset curriculum by default.
FRONTAL_RESET_RANGES: tuple[tuple[float, float], ...] = (
    (-math.pi / 4, math.pi / 4),
    (0.3, 1.4),
    (0.3, 0.6),
    (-math.pi / 8, math.pi / 8),
)


@dataclass(frozen=True)
class CurriculumConfig:
    """A reset curriculum (off by default, and in the ``paper`` preset): the camera bot's
    training resets widen from ``start_*`` ranges to the environment's ``reset_*`` ranges.
    Each range's bounds move linearly, by the widening w = (u - from) / (until - from)
    clipped to [0, 1], where u is the learner update of the policy playing the episode (so
    in-process and Ray actors widen alike, and a resumed run where it stood). Evaluation
    always uses the environment's own ranges: a run is judged on the reset it widens to."""

    widen_from_updates: int = 0
    """Learner update at which the resets start to widen (before it: the start ranges)."""
    widen_until_updates: int = 0
    """Learner update at which they reach the environment's ranges. 0: no curriculum."""
    start_azimuth: tuple[float, float] = FRONTAL_RESET_RANGES[0]
    """Reset azimuth range at the start, rad (default: ``cpu-demo``'s frontal reset)."""
    start_elevation: tuple[float, float] = FRONTAL_RESET_RANGES[1]
    """Reset elevation range at the start, rad."""
    start_distance: tuple[float, float] = FRONTAL_RESET_RANGES[2]
    """Reset distance range at the start, m."""
    start_yaw: tuple[float, float] = FRONTAL_RESET_RANGES[3]
    """Reset yaw range at the start, rad."""

    def __post_init__(self) -> None:
        _check_count(self, "widen_from_updates")
        _check_count(self, "widen_until_updates")
        if self.widen_until_updates and self.widen_until_updates <= self.widen_from_updates:
            raise ConfigError(
                f"CurriculumConfig.widen_until_updates={self.widen_until_updates} must exceed "
                f"widen_from_updates={self.widen_from_updates} (or be 0: no curriculum)"
            )
        for (lo, hi), name in zip(CAMBOT_RANGES, CAMBOT_JOINT_NAMES):
            _check_interval(self, f"start_{name}", lo, hi)

    @property
    def enabled(self) -> bool:
        """Whether the resets widen at all."""
        return self.widen_until_updates > 0

    @property
    def start_ranges(self) -> tuple[tuple[float, float], ...]:
        """The four start ranges in action order."""
        return (self.start_azimuth, self.start_elevation, self.start_distance, self.start_yaw)


@dataclass(frozen=True)
class RunConfig:
    """A training run: what to train, for how long, where to write."""

    env: EnvConfig = field(default_factory=EnvConfig)
    """The environment."""
    predictor: PredictorConfig = field(default_factory=PredictorConfig)
    """The predictor network."""
    agent: AgentConfig = field(default_factory=AgentConfig)
    """The camera agent."""
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    """Replay and rate limiting."""
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    """Reset curriculum of the training episodes (off by default)."""
    total_env_steps: int = 10_000_000
    """Agent steps of acting after which the run stops."""
    still_row_updates: int = 0
    """Predictor updates of each of Table 1's predictor-only rows (Blind, the Oracle's poses),
    which collect ``total_env_steps`` of experience with a still camera (0: as many updates as
    this run's learner takes, ``spi * (total_env_steps - min_size) / batch``). A still view's
    fit is done long before that budget; the presets that set it say where that was measured."""
    seed: int = 0
    """Seed of everything (environment, networks, sampling)."""
    device: str = "auto"
    """Torch device of the learner: auto (cuda when available), cpu, cuda, cuda:1, ..."""
    num_envs: int = 1
    """Environments the in-process actor steps in turn."""
    checkpoint_every_s: float = 600.0
    """Seconds between checkpoints (also one at the end)."""
    checkpoint_replay: bool = True
    """Save the replay buffer with each checkpoint, so that a resumed run continues
    exactly; off for huge buffers (a resumed run then refills replay first)."""
    milestone_every_steps: int = 0
    """Also keep the learner's state every this many env steps under RUN_DIR/milestones/
    (no replay; never pruned), so the run's progress can be evaluated afterwards
    (``looking time-to-effect``). 0: none."""
    log_every_updates: int = 50
    """Learner updates between two scalar logs."""
    threads: int = 0
    """torch intra-op threads (0: leave torch's default)."""
    compile: bool = False
    """torch.compile the networks (pays on GPU; on CPU its minutes of compiling rarely do)."""
    precision: Literal["fp32", "bf16"] = "fp32"
    """The learner's network arithmetic: ``bf16`` autocast (weights, optimizers and losses stay
    fp32) pays on GPUs and CPUs with bf16 units and is about 3x slower elsewhere (it warns)."""
    actors: int = 0
    """Acting processes run as Ray actors, each stepping ``num_envs`` environments
    (0: act in this process, no Ray)."""
    ray_address: str | None = None
    """Address of a running Ray cluster to join (None: start Ray on this machine)."""
    weights_every_updates: int = 10
    """K: learner updates between two publications of the policy weights; actors fetch
    the newest at each push (distributed runs)."""
    episodes_per_push: int = 1
    """Whole episodes an actor plays per Ray call and pushes to replay in one insert."""
    eval_every_s: float = 60.0
    """Seconds between two evaluator episodes without exploration noise (distributed
    runs; 0: no evaluator)."""
    max_actor_restarts: int = 100
    """Actor processes restarted after a crash before the run gives up."""
    backend: Literal["mujoco", "warp"] = "mujoco"
    """``mujoco``: C MuJoCo and OpenGL cameras, in process or on Ray actors. ``warp``:
    ``num_worlds`` worlds batched on ``device`` by MuJoCo Warp, replay in device memory
    (``pip install -e ".[warp]"``)."""
    num_worlds: int = 64
    """Worlds stepped together by the warp backend (ignored by the mujoco backend)."""
    preset: Annotated[str, tyro.conf.Suppress] = "custom"
    """Name of the preset this config came from (recorded, not used; set by ``--preset``)."""

    def __post_init__(self) -> None:
        if not isinstance(self.total_env_steps, int) or self.total_env_steps < 1:
            raise ConfigError(f"RunConfig.total_env_steps={self.total_env_steps!r} is out of range; allowed >= 1")
        if not isinstance(self.num_envs, int) or not 1 <= self.num_envs <= 1024:
            raise ConfigError(f"RunConfig.num_envs={self.num_envs!r} is out of range; allowed [1, 1024]")
        _check_range(self, "checkpoint_every_s", 0.0, 1e9)
        if not isinstance(self.still_row_updates, int) or isinstance(self.still_row_updates, bool) or self.still_row_updates < 0:
            raise ConfigError(f"RunConfig.still_row_updates={self.still_row_updates!r} is out of range; allowed integers >= 0 (0: the run's own count)")
        if not isinstance(self.milestone_every_steps, int) or self.milestone_every_steps < 0:
            raise ConfigError(f"RunConfig.milestone_every_steps={self.milestone_every_steps!r} is out of range; allowed integers >= 0")
        if not isinstance(self.log_every_updates, int) or self.log_every_updates < 1:
            raise ConfigError(f"RunConfig.log_every_updates={self.log_every_updates!r} is out of range; allowed >= 1")
        if self.precision not in ("fp32", "bf16"):
            raise ConfigError(f"RunConfig.precision={self.precision!r} is invalid; allowed 'fp32' or 'bf16'")
        for name, lo in (("actors", 0), ("weights_every_updates", 1), ("episodes_per_push", 1), ("max_actor_restarts", 0)):
            _check_count(self, name, lo)
        _check_range(self, "eval_every_s", 0.0, 1e9)
        if self.backend not in ("mujoco", "warp"):
            raise ConfigError(f"RunConfig.backend={self.backend!r} is invalid; allowed 'mujoco' or 'warp'")
        if not isinstance(self.num_worlds, int) or isinstance(self.num_worlds, bool) or not 1 <= self.num_worlds <= 1_000_000:
            raise ConfigError(f"RunConfig.num_worlds={self.num_worlds!r} is out of range; allowed [1, 1000000]")
        contrast, targets = self.agent.reward_contrast, self.env.target_sensors
        if contrast and len(contrast) != len(targets):
            raise ConfigError(
                f"AgentConfig.reward_contrast has {len(contrast)} factors for {len(targets)} target sensors {targets}; "
                "give one per target, in that order (--agent.reward-contrast C1 C2 ...), or none (--agent.reward-contrast with no value)"
            )
        if self.backend == "warp" and self.curriculum.enabled:
            raise ConfigError("RunConfig.curriculum is not implemented for backend='warp'; use the mujoco backend")
        if self.backend == "warp" and self.actors > 0:
            raise ConfigError("RunConfig.backend='warp' batches every world on one device; it does not combine with --actors (use 0)")
        if self.backend == "warp" and self.num_worlds * (self.env.steps_per_episode + 1) > self.replay.capacity:
            raise ConfigError(
                f"RunConfig.num_worlds={self.num_worlds} episodes of {self.env.steps_per_episode + 1} slots do not fit "
                f"ReplayConfig.capacity={self.replay.capacity}; raise the capacity or lower num_worlds"
            )
        if not (self.device in ("auto", "cpu", "cuda") or self.device.startswith("cuda:")):
            raise ConfigError(f"RunConfig.device={self.device!r} is invalid; allowed auto, cpu, cuda or cuda:N")


def config_to_dict(cfg: object) -> dict:
    """A JSON-ready dict of a (nested) config dataclass."""
    return dataclasses.asdict(cfg)  # type: ignore[arg-type]


#: Fields that earlier versions had and that were retired because no preset used them
#: (docs/design.md, "Retired"), with the values that ran this version's method. A saved config
#: that holds one at such a value still loads; any other value was another method, refused.
#: (Acting ahead, ``acting`` thread or process, played each episode with a policy one episode
#: older and is accepted: a resumed run acts in turn.)
RETIRED_FIELDS: dict[str, dict[str, tuple[object, ...]]] = {
    "EnvConfig": {"cambot_deadband": (0.0,)},
    "PredictorConfig": {"torso_blocks": (2,), "augment_scales": ("all",), "extra_updates": (0,)},
    "AgentConfig": {
        "torso_blocks": (2,),
        "reward": ("ce",),
        "noise_correlation": (0.0,),
        "augment_scales": ("all",),
        "action_penalty": (0.0,),
        "action_penalty_start_updates": (0,),
        "action_penalty_stop_updates": (None,),
        "policy_start_updates": (0,),
    },
    "RunConfig": {"acting": ("sequential", "thread", "process")},
}


def _build(cls: type, data: dict) -> object:
    kwargs = {}
    hints = {f.name: f for f in dataclasses.fields(cls)}
    retired = RETIRED_FIELDS.get(cls.__name__, {})
    for key, value in data.items():
        if key in retired and key not in hints:
            if value not in retired[key]:
                raise ConfigError(
                    f"{cls.__name__}.{key}={value!r}: this setting was retired (docs/design.md, 'Retired'); "
                    f"this version runs only {retired[key][0]!r}"
                )
            continue
        if key not in hints:
            raise ConfigError(f"{cls.__name__} has no field {key!r} (config from another version?)")
        sub = {
            "camera": CameraConfig,
            "env": EnvConfig,
            "predictor": PredictorConfig,
            "agent": AgentConfig,
            "replay": ReplayConfig,
            "curriculum": CurriculumConfig,
        }.get(key)
        if sub is not None and isinstance(value, dict):
            value = _build(sub, value)
        elif isinstance(value, list):
            value = tuple(value)
        kwargs[key] = value
    return cls(**kwargs)


def run_config_from_dict(data: dict) -> RunConfig:
    """Inverse of :func:`config_to_dict` for a RunConfig (validates every field)."""
    cfg = _build(RunConfig, data)
    assert isinstance(cfg, RunConfig)
    return cfg
