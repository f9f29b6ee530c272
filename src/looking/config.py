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
from typing import Annotated, Any, Literal

import tyro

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


def _check_shift(obj: object) -> None:
    """Raise ValueError unless ``obj.augment_shift`` is an integer in [0, 8] pixels and
    ``obj.augment_scales`` is all or widest."""
    value = obj.augment_shift
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= 8:
        raise ValueError(f"{type(obj).__name__}.augment_shift={value!r} is out of range; allowed integers in [0, 8] (pixels)")
    if obj.augment_scales not in ("all", "widest"):
        raise ValueError(f"{type(obj).__name__}.augment_scales={obj.augment_scales!r} is invalid; allowed 'all' or 'widest'")


def _check_count(obj: object, name: str) -> None:
    """Raise ValueError unless ``obj.<name>`` (a small count: residual blocks, extra updates)
    is an integer in [0, 8]."""
    value = getattr(obj, name)
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= 8:
        raise ValueError(f"{type(obj).__name__}.{name}={value!r} is out of range; allowed integers in [0, 8]")


def _check_update_count(obj: object, name: str) -> None:
    """Raise ValueError unless ``obj.<name>`` (a learner update count) is an integer >= 0."""
    value = getattr(obj, name)
    if not isinstance(value, int) or isinstance(value, bool) or value < 0:
        raise ValueError(f"{type(obj).__name__}.{name}={value!r} is out of range; allowed integers >= 0")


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
    physics_timestep: float | None = None
    """MuJoCo's integration step in seconds; it must divide ``hand_control_dt``. None: the
    hand model's own (2 ms). Not in the paper, which does not give its step. Why: physics is
    about a quarter of a ``cpu-demo`` step's wall time, and at 4 ms the hand's wrist angles
    stay within 0.016 rad and the camera within 8 mm of the 2 ms trajectory over an episode
    of the same controls (docs/benchmarks.md, "The physics step"): 1.18x the agent steps/s
    of real ``cpu-demo`` training (1.24x on session 29's host). ``cpu-demo``'s since session 29:
    on six fresh seeds its lasting passes were at 40,020 to 50,040 steps (docs/results-cpu-demo.md,
    "The 4 ms physics step on fresh seeds"); no other preset has it (none was measured)."""
    hand_keypoint_dt: float = 1.0
    """Seconds between the Perlin noise's random velocity keypoints."""
    hand_speed: float = 1.0
    """Each hand actuator's velocity range, in actuator ranges per second: keypoint
    velocities are drawn from U[-hand_speed, hand_speed] * (ctrl_max - ctrl_min)."""
    cambot_max_velocity: tuple[float, float, float, float] = (1.0, 0.6, 0.4, 1.0)
    """Joint velocity for action +1 (azimuth rad/s, elevation rad/s, distance m/s, yaw rad/s)."""
    cambot_time_constant: float = 0.5
    """Seconds for the camera bot's joints to reach 63% of a commanded velocity step (its inertia)."""
    cambot_deadband: float = 0.0
    """Fraction of the action range that static friction swallows (actions with |a| below
    it barely move the bot). 0 by default: the paper's camera bot has inertia, not a dead
    band, and a dead band flattens the critic where an untrained policy acts (|a| <= 0.05),
    so DPG gets no slope there. Inertia alone keeps Brownian actions from moving it much."""
    reset_azimuth: tuple[float, float] = CAMBOT_RESET_RANGES[0]
    """Reset range (min, max) of the camera bot's azimuth, rad, within [-pi, pi]."""
    reset_elevation: tuple[float, float] = CAMBOT_RESET_RANGES[1]
    """Reset range of the elevation, rad, within [0, pi] (pi/2 is straight above the hand)."""
    reset_distance: tuple[float, float] = CAMBOT_RESET_RANGES[2]
    """Reset range of the distance from the hand, m, within [0.2, 2]."""
    reset_yaw: tuple[float, float] = CAMBOT_RESET_RANGES[3]
    """Reset range of the yaw, rad, within [-pi, pi] (0 faces the hand). Default [-pi/2,
    pi/2]: the hand out of view about half the time (paper 4.1); the joint itself keeps
    its full turn."""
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
        if self.physics_timestep is not None:
            _check_range(self, "physics_timestep", 0.0, 0.02, lo_open=True)
            ratio = self.hand_control_dt / self.physics_timestep
            if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio):
                raise ValueError(
                    f"EnvConfig.physics_timestep={self.physics_timestep} does not divide hand_control_dt={self.hand_control_dt}; "
                    "allowed a step that fits a whole number of times into it (e.g. 0.002, 0.004, 0.005)"
                )
        _check_range(self, "hand_keypoint_dt", 0.0, 100.0, lo_open=True)
        _check_range(self, "hand_speed", 0.0, 100.0)
        if len(self.cambot_max_velocity) != 4 or not all(isinstance(v, (int, float)) and 0 < v <= 10 for v in self.cambot_max_velocity):
            raise ValueError(f"EnvConfig.cambot_max_velocity={self.cambot_max_velocity!r} is invalid; expected 4 values in (0, 10]")
        _check_range(self, "cambot_time_constant", 0.0, 100.0, lo_open=True)
        _check_range(self, "cambot_deadband", 0.0, 0.9)
        for (lo, hi), name in zip(CAMBOT_RANGES, CAMBOT_JOINT_NAMES):
            _check_interval(self, f"reset_{name}", lo, hi)
        _check_interval(self, "box_size_range", 0.005, 0.1)
        _check_interval(self, "occluder_size_range", 0.05, 2.0)
        _check_interval(self, "occluder_distance_range", 0.2, 2.0)
        if self.yaw_control not in ("agent", "look_at_hand"):
            raise ValueError(f"EnvConfig.yaw_control={self.yaw_control!r} is invalid; allowed 'agent' or 'look_at_hand'")
        if self.camera_pose is not None:
            if len(self.camera_pose) != 4:
                raise ValueError(f"EnvConfig.camera_pose={self.camera_pose!r} must have 4 values (azimuth, elevation, distance, yaw)")
            for value, (lo, hi), name in zip(self.camera_pose, CAMBOT_RANGES, CAMBOT_JOINT_NAMES):
                if not lo <= value <= hi:
                    raise ValueError(f"EnvConfig.camera_pose {name}={value} is out of range; allowed [{lo:.4g}, {hi:.4g}]")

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
    torso_blocks: int = 2
    """Residual blocks in each group of the torso (IMPALA's and the paper's: 2)."""
    mlp: tuple[int, ...] = (512, 512, 256)
    """Hidden sizes of the MLP after the torso."""
    learning_rate: float = 1e-4
    """Adam learning rate."""
    augment_shift: int = 0
    """Random-shift augmentation of the predictor's training windows (DrQ): each window is
    padded by this many pixels (edges repeated) and cropped back at a random offset, the
    same for all its frames and scales. Learner only; never at acting or evaluation. 0: off
    (the paper's)."""
    augment_scales: Literal["all", "widest"] = "all"
    """Which scales of a foveal camera the shift moves: ``all`` by the same pixels (so by a
    different angle in each), ``widest`` only the widest, the narrow ones left in place.
    No effect on a one-scale camera."""
    extra_updates: int = 0
    """Predictor-only updates after each joint update of the three networks, each on its own
    freshly sampled batch (0: one update of each network per batch, the paper's). These
    batches do not count against the samples-per-insert limiter, so the agent's updates per
    env step stay as the replay config sets them; only the predictor learns more per step."""

    def gamma_pred(self, control_dt: float) -> float:
        """The predictor's discount for a frame period ``control_dt`` (0.25 by default)."""
        return 0.5 ** (control_dt / self.half_life_s)

    def __post_init__(self) -> None:
        if not isinstance(self.num_atoms, int) or not 2 <= self.num_atoms <= 1001:
            raise ValueError(f"PredictorConfig.num_atoms={self.num_atoms!r} is out of range; allowed [2, 1001]")
        _check_range(self, "half_life_s", 0.0, 1e6, lo_open=True)
        _check_range(self, "learning_rate", 0.0, 1.0)
        _check_shift(self)
        if not self.torso_channels or any(c < 1 for c in self.torso_channels) or any(h < 1 for h in self.mlp):
            raise ValueError("PredictorConfig.torso_channels and mlp must be non-empty positive sizes")
        _check_count(self, "torso_blocks")
        _check_count(self, "extra_updates")


@dataclass(frozen=True)
class AgentConfig:
    """The D4PG camera agent (paper 3.3.1 and 3.4)."""

    policy_mlp: tuple[int, ...] = (256, 256, 256)
    """Hidden sizes of the policy head."""
    critic_mlp: tuple[int, ...] = (512, 512, 256)
    """Hidden sizes of the critic head."""
    torso_channels: tuple[int, ...] = (16, 32, 32)
    """Channels of the shared IMPALA torso (trained by the critic loss only)."""
    torso_blocks: int = 2
    """Residual blocks in each group of the torso (IMPALA's and the paper's: 2)."""
    num_atoms: int = 51
    """Atoms of the critic's return distribution."""
    gamma: float = 0.95
    """Critic discount (horizon about 20 steps = 4 s, enough to cross the workspace)."""
    n_step: int = 1
    """n of the n-step return. 1: on the toy problem (`looking bench nstep`) n = 1 learned best
    (final error 0.02 against 0.13 for n = 3 and 0.16 for n = 5 after 600 updates), and each
    window costs n + 2 predictor passes: the update runs 17% faster than with n = 3 (docs/learning.md)."""
    reward: Literal["ce", "kl"] = "ce"
    """What the learned reward r_t = -L_t measures. ``ce``: the distributional TD loss
    itself, the cross-entropy of the prediction against the projected target (paper eq. 3
    and Table 1's "TD error"); ``kl``: that cross-entropy minus the target's entropy."""
    reward_bound: float | None = None
    """Largest |reward|; rewards are clipped to [-reward_bound, 0]. None: 1.5 ln(num_atoms
    of the predictor) for ``ce`` (a uniform guess scores ln K; a prior-level one about
    3.8 of ln 51 = 3.93), 1.25 ln(num_atoms) for ``kl`` (a little above the KL of a point
    target against a uniform guess)."""
    v_min: float | None = None
    """Lowest critic atom. None: -reward_bound * (1 + gamma + ... ) = -reward_bound / (1 - gamma)."""
    v_max: float = 0.0
    """Highest critic atom (rewards are never positive)."""
    sigma: float = 0.3
    """Std of the Gaussian exploration noise added to actions while training (none in evaluation)."""
    noise_correlation: float = 0.0
    """rho of the exploration noise's AR(1) process within an episode (each step's noise
    ``rho * previous + sqrt(1 - rho^2) * fresh``, std ``sigma`` at every step; restarted each
    episode). Not in the paper: the actions are camera velocities, so correlated noise carries
    the camera further within an episode, as DDPG's Ornstein-Uhlenbeck noise does. 0:
    independent each step (D4PG's, the paper's)."""
    policy_lr: float = 1e-5
    """Adam learning rate of the policy head (0 freezes the policy: the Random baseline)."""
    critic_lr: float = 1e-4
    """Adam learning rate of the critic head and the shared torso."""
    target_tau: float = 0.005
    """Polyak factor of the policy and critic target networks (1 copies every update)."""
    grad_clip: float | None = 40.0
    """Clip each network's gradient norm to this (None: no clipping)."""
    augment_shift: int = 0
    """Random-shift augmentation of the agent's (critic's and policy's) training windows, as
    ``PredictorConfig.augment_shift`` but drawn separately. 0: off (the paper's)."""
    augment_scales: Literal["all", "widest"] = "all"
    """Which scales of a foveal camera the agent's shift moves (as ``PredictorConfig.augment_scales``)."""
    relabel_targets: bool = False
    """Train the critic and the policy on every sampled transition once per target sensor,
    each copy with that sensor's one-hot and its own learned reward -L^i (the predictor
    scores every sensor anyway). Off-policy, as D4PG is; the shared torso runs once and only
    the heads see the S copies. The same objective per target (each target's Q), more of
    it per update: like training a goal-conditioned critic on every goal (UVFA, HER). Not in
    the paper, which trains each transition for its episode's target only. False: the paper's."""
    reward_contrast: tuple[float, ...] = ()
    """Per-target scale of the learned reward's contrast, one factor c_i per entry of
    ``EnvConfig.target_sensors`` (empty: 1 for every target, the paper's). The critic and the
    policy learn from ``r' = -ln K + c_i (r + ln K)`` for target i, clipped to
    [-reward_bound, 0] (K the predictor's atoms; -ln K is a uniform guess's reward, the centre
    the scale stretches from). An offset per target does not change DPG's action gradient, so
    only the contrast between views moves. Not in the paper. Why: the views' returns differ
    half as much for wrist deviation as for flexion while one policy network serves both
    (docs/results-cpu-demo.md, "The fifteen-minute goal after fifteen candidates"). Evaluation
    always scores the unscaled L."""
    preact_penalty: float = 1e-3
    """Weight of a penalty on the policy's squared pre-tanh outputs. Not in the paper: without
    it DPG drives the tanh into saturation, where its gradient vanishes and the policy
    freezes at the corners of the action box (seen in a cpu-small run)."""
    action_penalty: float = 0.0
    """Weight of a penalty on the policy's squared actions (after the tanh, mean over the batch
    and the four joints), from learner update ``action_penalty_start_updates`` on. Not in the
    paper. Why: the camera bot is velocity-controlled and the agent sees only pixels, so a view
    inside the joints' ranges is held only by a policy whose velocities fall to zero there; DPG
    alone saturates the velocities wherever the critic's action gradient has a sign, and a
    policy whose best view is interior circles it (docs/results-cpu-demo.md, "Holding an interior
    view"). With the penalty an action component stays below full speed where the critic's
    |dQ/da| is below ``action_penalty / 2`` (its balance, a = 2 |dQ/da| / action_penalty).
    0: none (the paper's)."""
    action_penalty_start_updates: int = 0
    """Learner update from which ``action_penalty`` applies. Why not from the start: a policy
    held still before the critic has any contrast feeds the predictor too few views."""
    action_penalty_stop_updates: int | None = None
    """Learner update from which ``action_penalty`` no longer applies (None: never stops). Why:
    the penalty starts the predictor sooner but then keeps the camera from the close views where
    it improves most (docs/results-cpu-demo.md, "Holding an interior view"); a window uses it
    for the first part only."""
    eval_ema_rate: float | None = None
    """Keep, beside training, an exponential moving average of the agent's weights (torso,
    policy and critic): after every agent update ``ema <- ema + eval_ema_rate * (agent - ema)``,
    so it averages about the last 1 / eval_ema_rate updates. It only evaluates (``looking
    evaluate --policy ema``, ``looking time-to-effect --policy ema``): it never acts while
    training and trains nothing, so what is learned is the same bit for bit with or without it.
    Why: a policy that flickers between views from one milestone to the next can average to
    one that settles (docs/results-cpu-demo.md, "An averaged policy"). Not in the paper.
    None: none is kept."""
    policy_start_updates: int = 0
    """Learner updates before the policy's first gradient step; the predictor and the critic
    train from the first update, and until then the camera plays the untrained policy (which
    holds it almost still) plus exploration noise. Why: on a critic that has no contrast to
    learn yet, the first policy updates saturate its tanh and sweep the camera to a joint limit
    in every episode, and a predictor fed moving views at the bot's extremes does not start to
    read the pixels (docs/results-cpu-demo.md, "Where the time goes in a run"). 0: from the
    first update (the paper's)."""

    def __post_init__(self) -> None:
        _check_range(self, "gamma", 0.0, 1.0)
        if self.gamma >= 1.0 and self.v_min is None:
            raise ValueError("AgentConfig.gamma=1 needs an explicit v_min")
        if not isinstance(self.n_step, int) or not 1 <= self.n_step <= 50:
            raise ValueError(f"AgentConfig.n_step={self.n_step!r} is out of range; allowed [1, 50]")
        if not isinstance(self.num_atoms, int) or not 2 <= self.num_atoms <= 1001:
            raise ValueError(f"AgentConfig.num_atoms={self.num_atoms!r} is out of range; allowed [2, 1001]")
        _check_range(self, "sigma", 0.0, 10.0)
        _check_range(self, "noise_correlation", 0.0, 0.999)
        _check_range(self, "policy_lr", 0.0, 1.0)
        _check_range(self, "critic_lr", 0.0, 1.0)
        _check_range(self, "target_tau", 0.0, 1.0, lo_open=True)
        _check_range(self, "preact_penalty", 0.0, 1e3)
        if self.eval_ema_rate is not None:
            _check_range(self, "eval_ema_rate", 0.0, 1.0, lo_open=True)
        _check_update_count(self, "policy_start_updates")
        _check_range(self, "action_penalty", 0.0, 1e3)
        _check_update_count(self, "action_penalty_start_updates")
        stop = self.action_penalty_stop_updates
        if stop is not None and (not isinstance(stop, int) or isinstance(stop, bool) or stop <= self.action_penalty_start_updates):
            raise ValueError(
                f"AgentConfig.action_penalty_stop_updates={stop!r} is out of range; allowed None or an integer above "
                f"action_penalty_start_updates ({self.action_penalty_start_updates})"
            )
        _check_shift(self)
        _check_count(self, "torso_blocks")
        if self.reward not in ("ce", "kl"):
            raise ValueError(f"AgentConfig.reward={self.reward!r} is invalid; allowed 'ce' or 'kl'")
        if self.reward_bound is not None:
            _check_range(self, "reward_bound", 0.0, 1e6, lo_open=True)
        if not isinstance(self.reward_contrast, tuple) or not all(
            isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) and 0 < c <= 100 for c in self.reward_contrast
        ):
            raise ValueError(f"AgentConfig.reward_contrast={self.reward_contrast!r} is invalid; allowed a tuple of factors in (0, 100]")
        if self.grad_clip is not None:
            _check_range(self, "grad_clip", 0.0, 1e9, lo_open=True)
        if self.v_min is not None and not self.v_min < self.v_max:
            raise ValueError(f"AgentConfig.v_min={self.v_min} must be below v_max={self.v_max}")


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
            raise ValueError(f"ReplayConfig.capacity={self.capacity!r} is out of range; allowed >= 100")
        if not isinstance(self.batch_size, int) or not 1 <= self.batch_size <= 65536:
            raise ValueError(f"ReplayConfig.batch_size={self.batch_size!r} is out of range; allowed [1, 65536]")
        _check_range(self, "samples_per_insert", 0.0, 1e6, lo_open=True)
        if not isinstance(self.min_size, int) or not 1 <= self.min_size <= self.capacity:
            raise ValueError(f"ReplayConfig.min_size={self.min_size!r} is out of range; allowed [1, capacity={self.capacity}]")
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
    clipped to [0, 1], where u is the learner update of the policy playing the episode (the
    version every acting path already carries, so in-line, thread, process and Ray actors
    widen alike, and a resumed run where it stood). Evaluation always uses the
    environment's own ranges: a run is judged on the reset it widens to."""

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
        for name in ("widen_from_updates", "widen_until_updates"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise ValueError(f"CurriculumConfig.{name}={value!r} is out of range; allowed integers >= 0")
        if self.widen_until_updates and self.widen_until_updates <= self.widen_from_updates:
            raise ValueError(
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
    acting: Literal["sequential", "thread", "process"] = "sequential"
    """In-process runs. ``sequential``: play an episode with the current policy, then learn.
    ``thread`` or ``process``: play the next episode beside the learner's updates, in a thread
    or in a child process, with a copy of the policy taken before them (one episode older than
    the learner's; the same run either way, as reproducible under a seed). Measured on 2 cores
    in docs/benchmarks.md ("Training")."""
    compile: bool = False
    """torch.compile the networks (pays on GPU; on CPU its minutes of compiling rarely do)."""
    precision: Literal["fp32", "bf16"] = "fp32"
    """Network arithmetic of the learner: bf16 autocast (weights, optimizer and losses stay
    fp32) doubles throughput on GPUs and on CPUs with AMX or AVX512-BF16, and on a CPU without
    them is emulated, about 3x slower (the learner warns); fp32 is exact."""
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
    """Environment backend: ``mujoco`` (C MuJoCo and OpenGL cameras; in process or on Ray
    actors) or ``warp`` (``num_worlds`` worlds batched on ``device`` by MuJoCo Warp, one
    policy forward for all of them per step, replay in device memory; needs
    ``pip install -e ".[warp]"``)."""
    num_worlds: int = 64
    """Worlds stepped together by the warp backend (ignored by the mujoco backend)."""
    preset: Annotated[str, tyro.conf.Suppress] = "custom"
    """Name of the preset this config came from (recorded, not used; set by ``--preset``)."""

    def __post_init__(self) -> None:
        if not isinstance(self.total_env_steps, int) or self.total_env_steps < 1:
            raise ValueError(f"RunConfig.total_env_steps={self.total_env_steps!r} is out of range; allowed >= 1")
        if not isinstance(self.num_envs, int) or not 1 <= self.num_envs <= 1024:
            raise ValueError(f"RunConfig.num_envs={self.num_envs!r} is out of range; allowed [1, 1024]")
        _check_range(self, "checkpoint_every_s", 0.0, 1e9)
        if not isinstance(self.milestone_every_steps, int) or self.milestone_every_steps < 0:
            raise ValueError(f"RunConfig.milestone_every_steps={self.milestone_every_steps!r} is out of range; allowed integers >= 0")
        if not isinstance(self.log_every_updates, int) or self.log_every_updates < 1:
            raise ValueError(f"RunConfig.log_every_updates={self.log_every_updates!r} is out of range; allowed >= 1")
        if self.acting not in ("sequential", "thread", "process"):
            raise ValueError(f"RunConfig.acting={self.acting!r} is invalid; allowed 'sequential', 'thread' or 'process'")
        if self.precision not in ("fp32", "bf16"):
            raise ValueError(f"RunConfig.precision={self.precision!r} is invalid; allowed 'fp32' or 'bf16'")
        for name, lo in (("actors", 0), ("weights_every_updates", 1), ("episodes_per_push", 1), ("max_actor_restarts", 0)):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < lo:
                raise ValueError(f"RunConfig.{name}={value!r} is out of range; allowed integers >= {lo}")
        _check_range(self, "eval_every_s", 0.0, 1e9)
        if self.backend not in ("mujoco", "warp"):
            raise ValueError(f"RunConfig.backend={self.backend!r} is invalid; allowed 'mujoco' or 'warp'")
        if not isinstance(self.num_worlds, int) or isinstance(self.num_worlds, bool) or not 1 <= self.num_worlds <= 1_000_000:
            raise ValueError(f"RunConfig.num_worlds={self.num_worlds!r} is out of range; allowed [1, 1000000]")
        contrast, targets = self.agent.reward_contrast, self.env.target_sensors
        if contrast and len(contrast) != len(targets):
            raise ValueError(
                f"AgentConfig.reward_contrast has {len(contrast)} factors for {len(targets)} target sensors {targets}; "
                "give one per target, in that order (--agent.reward-contrast C1 C2 ...), or none (--agent.reward-contrast with no value)"
            )
        if self.backend == "warp" and self.curriculum.enabled:
            raise ValueError("RunConfig.curriculum is not implemented for backend='warp'; use the mujoco backend")
        if self.backend == "warp" and self.actors > 0:
            raise ValueError("RunConfig.backend='warp' batches every world on one device; it does not combine with --actors (use 0)")
        if self.backend == "warp" and self.num_worlds * (self.env.steps_per_episode + 1) > self.replay.capacity:
            raise ValueError(
                f"RunConfig.num_worlds={self.num_worlds} episodes of {self.env.steps_per_episode + 1} slots do not fit "
                f"ReplayConfig.capacity={self.replay.capacity}; raise the capacity or lower num_worlds"
            )
        if not (self.device in ("auto", "cpu", "cuda") or self.device.startswith("cuda:")):
            raise ValueError(f"RunConfig.device={self.device!r} is invalid; allowed auto, cpu, cuda or cuda:N")


def _smoke() -> RunConfig:
    return RunConfig(
        env=EnvConfig(camera=CameraConfig(kind="foveal"), episode_seconds=4.0),
        predictor=PredictorConfig(torso_channels=(8, 16, 16), mlp=(64, 64)),
        agent=AgentConfig(torso_channels=(8, 16, 16), policy_mlp=(64, 64), critic_mlp=(64, 64)),
        replay=ReplayConfig(capacity=2_000, batch_size=16, samples_per_insert=4.0, min_size=100),
        total_env_steps=400,
        checkpoint_every_s=20.0,
        log_every_updates=10,
        preset="smoke",
    )


def _cpu_small() -> RunConfig:
    # About 1/1000 of the paper's updates: the policy learns 10x faster than the paper's
    # 1e-5 so that something can be seen within two CPU hours.
    return RunConfig(
        env=EnvConfig(camera=CameraConfig(kind="foveal")),
        agent=AgentConfig(policy_lr=1e-4),
        replay=ReplayConfig(capacity=100_000, batch_size=32, samples_per_insert=8.0, min_size=2_000),
        total_env_steps=60_000,
        checkpoint_every_s=300.0,
        preset="cpu-small",
    )


def _cpu_demo() -> RunConfig:
    """The smallest honest version of the paper's experiment in which the camera agent
    learns to look on a 2-core CPU (docs/results-cpu-demo.md).

    The method is unchanged: a predictor learned from pixels and a D4PG agent rewarded by
    minus its TD loss, trained together from scratch. Reduced, against the paper:

    - the conventional 21 px camera, and two targets, wrist flexion and wrist deviation
      (the sensors the paper's agent learns first, figure 4a);
    - a frontal, closer reset: azimuth within pi/4 of the hand's front, elevation 0.3 to
      1.4 rad, distance 0.3 to 0.6 m, yaw within pi/8 of the hand (a predictor trained at
      this budget generalizes across these views but not across the whole sphere: measured
      with ``compare_views``, docs/evaluation.md);
    - smaller networks (torsos (8, 16, 16), predictor MLP (128,), policy (64, 64), critic
      (128, 128)), batch 32, predictor and critic learning rates 1e-3 and 3e-4 (3x the
      earlier preset's) and policy 3e-4;
    - a replay of the last 20,000 transitions: from one view the predictor learns wrist
      deviation within 2,000 updates, but trained on every view since the start it sat 1.2
      nats worse at the policy's views; the small replay keeps its data on the views the
      policy now visits (docs/results-cpu-demo.md, "A smaller replay");
    - (until session 29) 100,000 agent steps, 1.25x the 80,000 by which the five report
      seeds (7, 11, 12, 13, 14, none tuned on) had all passed the demo's tests; run on to the
      budget, seeds 7, 13 and 14 pass there and seeds 11 and 12 fail wrist deviation again
      (its policy has not settled on a view); fresh seeds 15 to 22 pass there. So the run's own
      policy passes at the budget on 11 of 13 seeds. The earlier preset (150,000 steps, a 100k
      replay, 3e-4 / 1e-4) passed four of five seeds, and seed 17 at no stable point by 200,000;
    - an average of the agent's weights kept for evaluation (``eval_ema_rate`` 4e-4, about the
      last 2,500 updates; it changes nothing learned), the policy this preset is judged by
      (``looking time-to-effect RUN --policy ema``): registered before its runs, on five fresh
      seeds (18 to 22) it passes from 60,000 steps on four and from 80,040 on the fifth and at
      every later point to 100,020, never later than the run's own policy (60,000 to 90,000), so
      the budget is 1.25x its slowest seed's 80,000-step milestone. Not yet run on seeds 11 and
      12, where the own policy fails at the budget.

    - wrist deviation's learned reward stretched twice about a uniform guess's
      (``reward_contrast`` (1, 2); its views differ half as much in their returns as
      flexion's, and one policy network serves both). Registered before its runs, on four
      fresh seeds (7, 41, 42, 43) the averaged policy passes at every milestone to 80,040
      from 40,020 (two seeds), 60,000 and 80,040: a median of 50,000 against the preset's
      60,000 before, the same worst (80,040), so the budget keeps its 1.25x margin; with
      fresh seeds 44 to 46 (40,020, 70,020, 40,020) the median of seven is 40,020
      (docs/results-cpu-demo.md, session 28);
    - a 4 ms physics step (``EnvConfig.physics_timestep`` 0.004; the hand model's is 2 ms),
      1.24x the agent steps/s alone; the wrist angles stay within 0.016 rad of the 2 ms path.
      Registered before its runs, on six fresh seeds (7, 47 to 51) the averaged policy passes
      at every milestone to 80,040 from 40,020 on one and from 50,040 on five: the worst
      seed at 50,040 (about 12 minutes alone), the median in wall time level with the 2 ms
      step's (docs/results-cpu-demo.md, session 29);
    - 70,000 agent steps (about 17,000 updates), 1.4x the slowest of those six seeds' lasting
      passes; every one of them passes at 70,020.

    Added for speed (docs/results-cpu-demo.md, "What each means gave"): 3-step returns (as
    Acme's D4PG; the paper does not say) and random-shift augmentation of the predictor's
    training windows by 2 px (DrQ; not in the paper), which on tuning seed 1 brought the
    training curves' separation from about 130,000 steps to 60,000 (flexion) and 80,000
    (deviation). A milestone every 10,000 steps, so that ``looking time-to-effect`` can
    find when the policy started to look.
    """
    targets = ("wrist_flexion", "wrist_deviation")
    quarter = math.pi / 4
    return RunConfig(
        env=EnvConfig(
            camera=CameraConfig(kind="conventional"),
            target_sensors=targets,
            reset_azimuth=(-quarter, quarter),
            reset_elevation=(0.3, 1.4),
            reset_distance=(0.3, 0.6),
            reset_yaw=(-math.pi / 8, math.pi / 8),
            physics_timestep=0.004,
        ),
        predictor=PredictorConfig(torso_channels=(8, 16, 16), mlp=(128,), learning_rate=1e-3, augment_shift=2),
        agent=AgentConfig(
            torso_channels=(8, 16, 16),
            policy_mlp=(64, 64),
            critic_mlp=(128, 128),
            policy_lr=3e-4,
            critic_lr=3e-4,
            n_step=3,
            eval_ema_rate=4e-4,
            reward_contrast=(1.0, 2.0),
        ),
        replay=ReplayConfig(capacity=20_000, batch_size=32, samples_per_insert=8.0, min_size=2_000),
        total_env_steps=70_000,
        milestone_every_steps=10_000,
        checkpoint_every_s=300.0,
        log_every_updates=100,
        preset="cpu-demo",
    )


def _cpu_paper() -> RunConfig:
    """The paper's world at the scale of a 2-core CPU (docs/results-cpu-paper.md).

    The environment is exactly ``EnvConfig()``'s, the paper's: the whole-sphere reset (the
    hand out of view about half the time), the foveal camera (5 x 21 px) and all five target
    sensors, no occluder, no sensor noise. Sized for this machine as ``cpu-demo`` is: its
    networks, batch 32, 3-step returns, 2 px predictor shift, and the 3x predictor and
    critic learning rates (1e-3, 3e-4) with a 2 px agent shift that ``cpu-demo``'s probes
    measured (docs/results-cpu-demo.md). Two additions that the paper does not have:

    - the reset curriculum (the issue allows it), widening from ``cpu-demo``'s frontal reset
      to the whole sphere between learner updates 2,500 and 20,000 (about 12,000 and 82,000
      env steps), so the predictor first learns where it generalizes; every evaluation is on
      the whole sphere;
    - target relabelling (``AgentConfig.relabel_targets``): every sampled transition trains
      the critic and the policy once per target with that target's own learned reward, so
      each of the five targets' Q sees all the data (1.04x per update here). Without it no
      seed passed on both wrists by 120,000 steps.

    240,000 env steps, a milestone every 20,000 (``looking time-to-effect --targets
    wrist_flexion wrist_deviation``). At 200,000 (the budget until 2026-12-22) seeds 2 and 3
    passed both wrists first at 180,000 (seed 2's deviation then narrowly missed at 200,000,
    p = 0.050) and fresh seeds 4 and 5 at 200,000 only: at the edge. 240,000 was registered on
    fresh seed 6 before its run (adopted if it passed both wrists at 200,000, 220,000 and
    240,000); it passes both at every milestone from 160,020, so 240,000 is 1.2x the slowest
    of seeds 2 to 6 (docs/results-cpu-paper.md).
    """
    base = _cpu_demo()
    return dataclasses.replace(
        base,
        env=EnvConfig(camera=CameraConfig(kind="foveal")),
        predictor=dataclasses.replace(base.predictor, learning_rate=1e-3),
        # (cpu-demo's reward contrast is per wrist target and was not measured in this world)
        agent=dataclasses.replace(base.agent, critic_lr=3e-4, augment_shift=2, relabel_targets=True, reward_contrast=()),
        # Measured with a 100k replay; cpu-demo's 20k replay is not yet measured in this world.
        replay=dataclasses.replace(base.replay, capacity=100_000),
        curriculum=CurriculumConfig(widen_from_updates=2_500, widen_until_updates=20_000),
        total_env_steps=240_000,
        milestone_every_steps=20_000,
        preset="cpu-paper",
    )


def _paper() -> RunConfig:
    return RunConfig(
        env=EnvConfig(camera=CameraConfig(kind="foveal")),
        replay=ReplayConfig(capacity=1_000_000, batch_size=256, samples_per_insert=8.0, min_size=10_000),
        total_env_steps=200_000_000,
        checkpoint_replay=False,
        preset="paper",
    )


#: Named starting points for ``looking train --preset``; flags given after it override fields.
PRESETS: dict[str, RunConfig] = {
    "smoke": _smoke(),
    "cpu-small": _cpu_small(),
    "cpu-demo": _cpu_demo(),
    "cpu-paper": _cpu_paper(),
    "paper": _paper(),
}


def preset_config(name: str, **changes: Any) -> RunConfig:
    """The preset ``name`` with ``changes`` (field=value) applied; a clear error for an unknown name."""
    if name not in PRESETS:
        raise ValueError(f"preset={name!r} is unknown; allowed {', '.join(PRESETS)}")
    return dataclasses.replace(PRESETS[name], **changes) if changes else PRESETS[name]


def with_torso_blocks(cfg: RunConfig, blocks: int) -> RunConfig:
    """``cfg`` with ``blocks`` residual blocks per group in both torsos, the predictor's and the
    agent's (``PredictorConfig.torso_blocks`` and ``AgentConfig.torso_blocks``)."""
    return dataclasses.replace(
        cfg, predictor=dataclasses.replace(cfg.predictor, torso_blocks=blocks), agent=dataclasses.replace(cfg.agent, torso_blocks=blocks)
    )


def config_to_dict(cfg: object) -> dict:
    """A JSON-ready dict of a (nested) config dataclass."""
    return dataclasses.asdict(cfg)  # type: ignore[arg-type]


def _build(cls: type, data: dict) -> object:
    kwargs = {}
    hints = {f.name: f for f in dataclasses.fields(cls)}
    for key, value in data.items():
        if key not in hints:
            raise ValueError(f"{cls.__name__} has no field {key!r} (config from another version?)")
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
