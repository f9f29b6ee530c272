"""The batched environment on MuJoCo Warp: every world on one device, as torch tensors.

:class:`WarpVecEnv` runs ``num_worlds`` copies of the look-at task of
:mod:`looking.env.task` in one ``mujoco_warp`` data object, with the hand's Perlin
driver, reset randomization, sensors, noise and the analysis ``info`` computed in torch on
the same device, and the cameras ray-traced by ``mujoco_warp``'s batched renderer (one model
camera per scale, see :func:`looking.env.scene._add_scale_cameras`). Nothing leaves the
device unless the caller moves it.

Semantics, and where they differ from :class:`looking.env.gym.LookAtEnv`:

- Every world resets together. Episodes end only by the time limit, so worlds that start
  together stay in lockstep; the vector API's ``NEXT_STEP`` autoreset then means: the
  ``step`` after a truncation resets every world and returns the first observation (reward
  0, no termination or truncation).
- Physics runs in float32 (``mujoco_warp``'s precision); C MuJoCo uses float64.
- The ray tracer draws no transparency and no sites (the agent's camera draws neither
  anyway: our hand geoms are opaque, touch pads are sites), and samples one ray per pixel
  unless ``samples_per_pixel`` asks for more (the checker floor then aliases less).
- Random numbers come from a torch generator on the device: the same seed gives the same
  worlds, but not the same worlds as the CPU environment with that seed (the
  distributions are the same; ``tests/test_warp_backend.py`` checks both).

``warp`` and ``mujoco_warp`` are imported only when this backend is built; without them
:func:`require_warp` says how to install them.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Iterator
from types import ModuleType
from typing import Any

import mujoco
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from looking.config import CAMBOT_RANGES, EnvConfig
from looking.env.camera import CameraGeometry
from looking.env.driver import catmull_rom
from looking.env.reset import batched_reset_pose
from looking.env.scene import FLOOR_GROUP, OUT_OF_SCENE, PROP_GROUP, build_scene
from looking.env.sensors import SensorReader, build_registry, resolve
from looking.env.subjects import subject_for
from looking.env.task import SETTLE_SECONDS, LookAtTask
from looking.errors import ConfigError

#: The mujoco-warp release this backend is written against (its API changes between releases).
MUJOCO_WARP_VERSION = "4.0.0"
#: Contacts and constraint rows allocated per world: measured maxima in 300 Perlin-driven
#: steps of the CPU environment are 14 contacts and 75 rows; these leave 3-4x headroom.
NCONMAX_PER_WORLD = 48
NJMAX_PER_WORLD = 320

log = logging.getLogger(__name__)

INSTALL_HINT = 'pip install -e ".[warp]"  (or: pip install "mujoco-warp==4.0.0" warp-lang)'


class MissingBackend(ImportError):
    """The warp backend was asked for without its packages (the message says how to install them)."""


def require_warp() -> tuple[ModuleType, ModuleType]:
    """Import ``warp`` and ``mujoco_warp``, or raise :class:`MissingBackend` saying how to install them."""
    try:
        import warp

        # Warnings only (logging.WARNING): no init banner, no line per kernel module loaded.
        warp.config.log_level = max(getattr(warp.config, "log_level", 30), 30)
        import mujoco_warp
    except ImportError as exc:
        raise MissingBackend(
            f"the warp backend needs the optional packages warp-lang and mujoco-warp ({exc}); install them with: {INSTALL_HINT}"
        ) from exc
    version = getattr(mujoco_warp, "__version__", None)
    if version is None:
        from importlib.metadata import version as dist_version

        version = dist_version("mujoco-warp")
    if version != MUJOCO_WARP_VERSION:
        raise MissingBackend(
            f"the warp backend is written for mujoco-warp {MUJOCO_WARP_VERSION}, found {version}; install it with: {INSTALL_HINT}"
        )
    warp.init()
    return warp, mujoco_warp


class BatchedPerlinDriver:
    """:class:`looking.env.driver.PerlinDriver` for W worlds at once, in torch.

    All worlds share the time (they reset together); each has its own keypoints.
    """

    def __init__(
        self, ctrl_range: np.ndarray, speed: float, keypoint_dt: float, duration: float, num_worlds: int, device: torch.device
    ) -> None:
        self.lo = torch.as_tensor(ctrl_range[:, 0], dtype=torch.float32, device=device)
        self.hi = torch.as_tensor(ctrl_range[:, 1], dtype=torch.float32, device=device)
        self.vmax = speed * (self.hi - self.lo)
        self.keypoint_dt = keypoint_dt
        self.num_keypoints = int(math.ceil(duration / keypoint_dt)) + 3
        self.keypoints = torch.zeros(num_worlds, self.num_keypoints, len(self.lo), device=device)
        self.target = torch.zeros(num_worlds, len(self.lo), device=device)
        self.time = 0.0

    def reset(self, generator: torch.Generator, initial_target: torch.Tensor) -> torch.Tensor:
        """New velocity curves for every world; returns the (W, A) targets."""
        u = torch.rand(self.keypoints.shape, generator=generator, device=self.keypoints.device) * 2.0 - 1.0
        self.keypoints = u * self.vmax
        self.target = torch.clamp(initial_target.to(torch.float32), self.lo, self.hi)
        self.time = 0.0
        return self.target.clone()

    def step(self, dt: float) -> torch.Tensor:
        """Advance every world by ``dt`` (midpoint rule); returns the (W, A) targets."""
        s = (self.time + 0.5 * dt) / self.keypoint_dt
        i = min(int(math.floor(s)), self.num_keypoints - 4)
        f = s - i
        p = [self.keypoints[:, min(max(i + j, 0), self.num_keypoints - 1)] for j in range(4)]
        v = catmull_rom(p[0], p[1], p[2], p[3], f)
        self.target = torch.clamp(self.target + v * dt, self.lo, self.hi)
        self.time += dt
        return self.target.clone()


def project_batched(
    geometry: CameraGeometry, cam_pos: torch.Tensor, cam_xmat: torch.Tensor, points: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """:meth:`CameraGeometry.project` for W cameras: (W, 3), (W, 3, 3), (W, P, 3) ->
    uv (W, N, P, 2) and visible (W, N, P)."""
    local = torch.einsum("wpi,wij->wpj", points - cam_pos[:, None], cam_xmat)
    depth = -local[..., 2]
    safe = torch.where(depth.abs() > 1e-9, depth, torch.full_like(depth, 1e-9))
    tx, ty = local[..., 0] / safe, local[..., 1] / safe  # (W, P)
    centers = torch.as_tensor(geometry.centers, dtype=points.dtype, device=points.device)[None, :, None]
    half = torch.as_tensor(geometry.half_widths, dtype=points.dtype, device=points.device)[None, :, None]
    u = (tx[:, None] - centers) / half
    v = -ty[:, None] / half
    visible = (depth[:, None] > 0) & (u.abs() <= 1.0) & (v.abs() <= 1.0)
    return torch.stack([u, v], dim=-1), visible


class WarpVecEnv(VectorEnv):
    """``num_worlds`` look-at worlds on one device (see the module docstring).

    Args:
        config: the environment configuration (the same as the CPU environment's).
        num_worlds: worlds W stepped in parallel.
        device: warp device, ``"cpu"`` or ``"cuda[:i]"``; torch tensors live on the
            matching torch device.
        seed: seeds the torch generator when ``reset`` gets no seed.
        samples_per_pixel: rays per pixel and axis (1: one ray; 2: 4 rays averaged).
        use_graphs: on a GPU, replay the physics steps as CUDA graphs (see :meth:`_physics`).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        config: EnvConfig,
        num_worlds: int,
        device: str = "cpu",
        seed: int | None = None,
        samples_per_pixel: int = 1,
        use_graphs: bool = True,
    ) -> None:
        if not isinstance(num_worlds, int) or num_worlds < 1:
            raise ValueError(f"num_worlds={num_worlds!r} must be a positive integer")
        wp, mjw = require_warp()
        self._wp, self._mjw = wp, mjw
        self.use_graphs = use_graphs
        self._graphs: dict[int, Any] = {}
        self._warmed: set[int] = set()
        self._graph_stream: Any = None
        self.config = cfg = config
        self.subject = subject = subject_for(cfg)
        self.num_envs = num_worlds
        self.wp_device = wp.get_device(device)
        self.device = torch.device(wp.device_to_torch(self.wp_device))
        self.model, self.ids = build_scene(cfg)
        m, ids = self.model, self.ids
        if (ids.servo_qpos < 0).any():
            others = [m.actuator(int(a)).name for a, q in zip(ids.subject_actuators, ids.servo_qpos) if q < 0]
            raise ConfigError(
                f"the warp backend drives position servos on joints only; subject {subject.name!r} has other actuators ({', '.join(others[:4])}); use --backend mujoco"
            )
        self.registry = build_registry(m, subject)
        self.sensors = SensorReader(resolve(self.registry, cfg.target_sensors), m)
        self.geometry = CameraGeometry.from_config(cfg.camera)
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(0 if seed is None else int(seed))
        timestep = m.opt.timestep
        self.substeps_per_control = max(1, int(round(cfg.hand_control_dt / timestep)))
        self.controls_per_step = max(1, int(round(cfg.control_dt / (self.substeps_per_control * timestep))))
        self.settle_steps = max(1, int(round(SETTLE_SECONDS / timestep)))
        W = num_worlds
        with wp.ScopedDevice(self.wp_device):
            self.mw = mjw.put_model(m)
            self.dw = mjw.make_data(m, nworld=W, nconmax=NCONMAX_PER_WORLD, njmax=NJMAX_PER_WORLD)
            # Per-world model fields that reset randomizes (box, occluder, lights).
            for name in ("geom_size", "geom_rbound", "geom_aabb", "geom_rgba", "light_dir", "light_diffuse"):
                arr = getattr(self.mw, name)
                host = arr.numpy()
                setattr(self.mw, name, wp.array(np.repeat(host[:1], W, axis=0), dtype=arr.dtype))
            shown = subject.collision_groups if cfg.camera.render_geometry == "collision" else subject.visual_groups
            groups = sorted({PROP_GROUP, FLOOR_GROUP, *shown})
            self.rc = mjw.create_render_context(
                m,
                nworld=W,
                cam_res=(cfg.camera.resolution, cfg.camera.resolution),
                render_rgb=True,
                render_depth=False,
                render_seg=False,
                enabled_geom_groups=groups,
                cam_active=[int(c) for c in ids.scale_cameras],
                render_skybox=True,
                use_shadows=False,
                samples_per_pixel=samples_per_pixel,
            )
        t = wp.to_torch
        d, mw = self.dw, self.mw
        self.qpos, self.qvel, self.ctrl, self.act = t(d.qpos), t(d.qvel), t(d.ctrl), t(d.act)
        self.qacc_warmstart, self.time = t(d.qacc_warmstart), t(d.time)
        self.mocap_pos, self.mocap_quat = t(d.mocap_pos), t(d.mocap_quat)
        self.sensordata, self.xpos, self.xmat = t(d.sensordata), t(d.xpos), t(d.xmat)
        self.xanchor, self.site_xpos = t(d.xanchor), t(d.site_xpos)
        self.cam_xpos, self.cam_xmat = t(d.cam_xpos), t(d.cam_xmat)
        self.overflow = t(d.overflow)
        self.geom_size, self.geom_rbound, self.geom_aabb = t(mw.geom_size), t(mw.geom_rbound), t(mw.geom_aabb)
        self.geom_rgba, self.light_dir, self.light_diffuse = t(mw.geom_rgba), t(mw.light_dir), t(mw.light_diffuse)
        self._rgb_packed = t(self.rc.rgb_data).view(torch.int32)
        dev = self.device
        # Every actuator is a position servo on a joint (checked above): it starts at its joint.
        self._servo_qpos = torch.as_tensor(ids.servo_qpos, device=dev)
        self._subject_qpos = torch.as_tensor(ids.subject_qpos, device=dev)
        self._subject_lo = torch.as_tensor(ids.subject_joint_ranges[:, 0], dtype=torch.float32, device=dev)
        self._subject_hi = torch.as_tensor(ids.subject_joint_ranges[:, 1], dtype=torch.float32, device=dev)
        self._cambot_qpos = torch.as_tensor(ids.cambot_qpos, device=dev)
        self._cambot_dof = torch.as_tensor(ids.cambot_dof, device=dev)
        self._cambot_act = torch.as_tensor(ids.cambot_actuators, device=dev)
        self._range_lo = torch.tensor([lo for lo, _ in CAMBOT_RANGES], dtype=self.qpos.dtype, device=dev)
        self._range_hi = torch.tensor([hi for _, hi in CAMBOT_RANGES], dtype=self.qpos.dtype, device=dev)
        self._subject_act = torch.as_tensor(ids.subject_actuators, device=dev)
        self._action_scale = torch.as_tensor(np.asarray(cfg.cambot_max_velocity), dtype=torch.float32, device=dev)
        self._center = torch.as_tensor(ids.center, dtype=torch.float32, device=dev)
        self._box_lo, self._box_hi = ids.box_offset.tolist()
        self._key_bodies = torch.as_tensor(ids.key_bodies, device=dev)
        self._sensor_adr = [torch.as_tensor([m.sensor_adr[i] for i in s.sensor_ids], device=dev) for s in self.sensors.specs]
        self.sensor_bounds = torch.as_tensor(self.sensors.bounds, dtype=torch.float32, device=dev)
        self._sigma = cfg.sensor_noise_alpha * (self.sensor_bounds[:, 1] - self.sensor_bounds[:, 0]) / 2.0
        self._yaw_parent = int(m.body_parentid[m.joint("cambot:yaw").bodyid[0]])
        self.driver = BatchedPerlinDriver(
            m.actuator_ctrlrange[ids.subject_actuators], cfg.hand_speed, cfg.hand_keypoint_dt, cfg.episode_seconds, W, dev
        )
        self.target_index = torch.zeros(W, dtype=torch.long, device=dev)
        self.step_count = 0
        self._needs_reset = True

        n, res, S = cfg.camera.scales, cfg.camera.resolution, len(cfg.target_sensors)
        self.single_observation_space = spaces.Dict(
            {
                "image": spaces.Box(0, 255, shape=(n, res, res, 3), dtype=np.uint8),
                "target": spaces.Box(0.0, 1.0, shape=(S,), dtype=np.float32),
            }
        )
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, W)
        self.action_space = batch_space(self.single_action_space, W)

    # -- helpers -------------------------------------------------------------------

    @property
    def max_episode_steps(self) -> int:
        """Agent steps before truncation."""
        return self.config.steps_per_episode

    def _uniform(self, lo: Any, hi: Any, shape: tuple[int, ...]) -> torch.Tensor:
        lo = torch.as_tensor(lo, dtype=torch.float32, device=self.device)
        hi = torch.as_tensor(hi, dtype=torch.float32, device=self.device)
        return lo + torch.rand(shape, generator=self.generator, device=self.device) * (hi - lo)

    @contextlib.contextmanager
    def _on_device(self) -> Iterator[None]:
        """Warp launches on our device and, on a GPU, on torch's current stream: the
        tensors torch writes (controls, qpos, model fields) are then ordered before the
        kernels that read them, and the images after the kernels that write them."""
        with contextlib.ExitStack() as stack:
            stack.enter_context(self._wp.ScopedDevice(self.wp_device))
            if self.device.type == "cuda":
                stack.enter_context(self._wp.ScopedStream(self._wp.stream_from_torch(torch.cuda.current_stream(self.device))))
            yield

    def _launch(self, fn: Any, *args: Any) -> None:
        with self._on_device():
            fn(self.mw, self.dw, *args)

    def _physics(self, nstep: int) -> None:
        """``nstep`` MuJoCo steps of every world.

        On a GPU the loop is recorded once as a CUDA graph (after one eager run has loaded its
        kernels) and replayed: a control period is ~10 steps of ~100 kernels each, whose
        launch overhead would otherwise dominate. Graphs cannot be captured on torch's
        default stream, so they run on a stream of their own that waits for torch's before
        and is waited for after: the order of torch's writes and warp's reads is kept.
        """
        if self.device.type == "cuda" and self.use_graphs and (nstep in self._graphs or nstep in self._warmed):
            wp = self._wp
            torch_stream = wp.stream_from_torch(torch.cuda.current_stream(self.device))
            if self._graph_stream is None:
                self._graph_stream = wp.Stream(self.wp_device)
            self._graph_stream.wait_stream(torch_stream)
            try:
                with wp.ScopedDevice(self.wp_device), wp.ScopedStream(self._graph_stream):
                    if nstep not in self._graphs:
                        with wp.ScopedCapture() as capture:
                            for _ in range(nstep):
                                self._mjw.step(self.mw, self.dw)
                        self._graphs[nstep] = capture.graph
                    wp.capture_launch(self._graphs[nstep])
                return
            except Exception as exc:  # fall back to eager launches, loudly
                log.warning("CUDA graph capture of mujoco_warp.step failed (%s); stepping without graphs", exc)
                self.use_graphs = False
                self._graphs.clear()
            finally:
                torch_stream.wait_stream(self._graph_stream)
        with self._on_device():
            for _ in range(nstep):
                self._mjw.step(self.mw, self.dw)
        self._warmed.add(nstep)

    def _check_overflow(self) -> None:
        """Fail loudly when a world ran out of contact or constraint slots (mujoco_warp
        would drop contacts silently); checked once per episode, at its end."""
        bad = torch.nonzero(self.overflow).flatten()
        if len(bad):
            raise RuntimeError(
                f"mujoco_warp overflowed (bitmask {int(self.overflow[bad[0]])}) in worlds {bad[:10].tolist()}: "
                f"raise NCONMAX_PER_WORLD={NCONMAX_PER_WORLD} / NJMAX_PER_WORLD={NJMAX_PER_WORLD} in looking.env.warp_backend"
            )

    def _set_box_size(self, g: int, half: torch.Tensor) -> None:
        """Per-world :func:`looking.env.scene.set_box_size`: half extents (W, 3) of box geom ``g``."""
        self.geom_size[:, g] = half
        self.geom_rbound[:, g] = half.norm(dim=-1)
        self.geom_aabb[:, g, 0] = 0.0
        self.geom_aabb[:, g, 1] = half

    def _point_at_hand(self) -> None:
        """Batched :meth:`LookAtTask._point_at_hand` (the Geometric baseline's yaw)."""
        p = self._yaw_parent
        v = torch.einsum("wji,wj->wi", self.xmat[:, p], self.xpos[:, self._key_bodies].mean(dim=1) - self.xpos[:, p])
        self.qpos[:, self._cambot_qpos[3]] = torch.atan2(-v[:, 1], -v[:, 0])
        self.qvel[:, self._cambot_dof[3]] = 0.0
        self._launch(self._mjw.kinematics)  # positions and cameras, not the sensors (as the CPU task)
        self._launch(self._mjw.camlight)

    # -- reset / step --------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        """Reset every world. ``options={"target_index": i or (W,) ints}`` fixes the targets."""
        if seed is not None:
            self.generator.manual_seed(int(seed))
        cfg, ids, W = self.config, self.ids, self.num_envs
        self._launch(self._mjw.reset_data)
        self.qpos[:, self._subject_qpos] = self._uniform(self._subject_lo, self._subject_hi, (W, len(self._subject_lo)))
        self.qpos[:, self._cambot_qpos] = batched_reset_pose(self._uniform, cfg.cambot_reset_ranges, cfg.camera_pose, W)
        offset = self._uniform(self._box_lo, self._box_hi, (W, 3))  # drawn for every subject, as on the CPU
        if ids.box_in_scene:
            self.mocap_pos[:, ids.box_mocap] = self._center + offset
        else:
            self.mocap_pos[:, ids.box_mocap] = torch.tensor(OUT_OF_SCENE, dtype=self.mocap_pos.dtype, device=self.device)
        self._set_box_size(ids.box_geom, self._uniform(*cfg.box_size_range, (W, 3)))
        yaw = self._uniform(-math.pi, math.pi, (W,))
        zero = torch.zeros_like(yaw)
        self.mocap_quat[:, ids.box_mocap] = torch.stack([torch.cos(yaw / 2), zero, zero, torch.sin(yaw / 2)], dim=-1)
        if cfg.randomize_lighting:
            for light in ids.lights:
                xy = self._uniform(-1.0, 1.0, (W, 2))
                direction = torch.cat([xy, -self._uniform(0.5, 1.5, (W, 1))], dim=-1)
                self.light_dir[:, light] = direction / direction.norm(dim=-1, keepdim=True)
                self.light_diffuse[:, light] = self._uniform(0.3, 0.7, (W, 1)).expand(W, 3)
        if ids.occluder_mocap >= 0:
            self._place_occluder()
        S = len(cfg.target_sensors)
        chosen = None if options is None else options.get("target_index")
        drawn = torch.randint(S, (W,), generator=self.generator, device=self.device)
        if chosen is None:
            self.target_index = drawn
        else:
            self.target_index = torch.as_tensor(chosen, dtype=torch.long, device=self.device).expand(W).clone()
            if bool(((self.target_index < 0) | (self.target_index >= S)).any()):
                raise ValueError(f"target_index={chosen!r} is out of range; allowed [0, {S - 1}]")
        self.ctrl[:, self._subject_act] = self.driver.reset(self.generator, self.qpos[:, self._servo_qpos])
        self.ctrl[:, self._cambot_act] = 0.0
        self._physics(self.settle_steps)
        self.qvel[:, self._cambot_dof] = 0.0
        self.time.zero_()
        self._launch(self._mjw.forward)
        if cfg.yaw_control == "look_at_hand":
            self._point_at_hand()
        self.step_count = 0
        self._needs_reset = False
        return self._observation(), self._info()

    def _place_occluder(self) -> None:
        cfg, ids, W = self.config, self.ids, self.num_envs
        g = ids.occluder_geom
        wh = self._uniform(*cfg.occluder_size_range, (W, 2))
        self._set_box_size(g, torch.cat([wh / 2, torch.full((W, 1), 0.005, device=self.device)], dim=-1))
        self.geom_rgba[:, g] = torch.cat([self._uniform(0.0, 1.0, (W, 3)), torch.ones(W, 1, device=self.device)], dim=-1)
        az = self._uniform(-math.pi, math.pi, (W,))
        el = self._uniform(0.0, math.pi, (W,))
        dist = self._uniform(*cfg.occluder_distance_range, (W,))
        unit = torch.stack([torch.cos(el) * torch.cos(az), torch.cos(el) * torch.sin(az), torch.sin(el)], dim=-1)
        pos = self._center + dist[:, None] * unit
        self.mocap_pos[:, ids.occluder_mocap] = pos
        self.mocap_quat[:, ids.occluder_mocap] = _look_at_quat_batched(pos, self._center)

    def step(self, actions: Any) -> tuple[dict[str, torch.Tensor], torch.Tensor, torch.Tensor, torch.Tensor, dict[str, Any]]:
        """One control period in every world; rewards are 0 (the learner computes them)."""
        W = self.num_envs
        zeros = torch.zeros(W, device=self.device)
        false = torch.zeros(W, dtype=torch.bool, device=self.device)
        if self._needs_reset:  # NEXT_STEP autoreset: every world truncated together
            obs, info = self.reset()
            return obs, zeros, false, false.clone(), info
        a = torch.as_tensor(actions, dtype=torch.float32, device=self.device)
        if a.shape != (W, 4):
            raise ValueError(f"actions must have shape ({W}, 4), got {tuple(a.shape)}")
        if not bool(torch.isfinite(a).all()):
            raise ValueError("actions must be finite")
        self.ctrl[:, self._cambot_act] = a.clamp(-1.0, 1.0) * self._action_scale
        self.simulate_control_period()
        if self.config.yaw_control == "look_at_hand":
            self._point_at_hand()
        self.step_count += 1
        truncated = self.step_count >= self.max_episode_steps
        self._needs_reset = truncated
        if truncated:
            self._check_overflow()
        return self._observation(), zeros, false, torch.full((W,), truncated, dtype=torch.bool, device=self.device), self._info()

    def simulate_control_period(self) -> None:
        """The physics of one agent step: the hand driver's targets and MuJoCo steps, with the
        camera bot's controls as they are (no rendering, no readings)."""
        dt = self.substeps_per_control * self.model.opt.timestep
        for _ in range(self.controls_per_step):
            self.ctrl[:, self._subject_act] = self.driver.step(dt)
            self._physics(self.substeps_per_control)
            self._hold_in_range()

    def _hold_in_range(self) -> None:
        """Batched :func:`looking.env.scene.hold_in_range`: the camera bot has no limit constraints."""
        q = self.qpos[:, self._cambot_qpos]
        held = torch.minimum(torch.maximum(q, self._range_lo), self._range_hi)
        out = held != q
        self.qpos[:, self._cambot_qpos] = held
        self.qvel[:, self._cambot_dof] = torch.where(out, torch.zeros_like(held), self.qvel[:, self._cambot_dof])

    # -- observation and readings --------------------------------------------------

    def render_agent(self) -> torch.Tensor:
        """Every world's scales, (W, N, R, R, 3) uint8 on the device."""
        with self._on_device():
            self._mjw.refit_bvh(self.mw, self.dw, self.rc)
            self._mjw.render(self.mw, self.dw, self.rc)
        n, r = self.config.camera.scales, self.config.camera.resolution
        packed = self._rgb_packed.reshape(self.num_envs, n, r, r)
        return torch.stack([(packed >> 16) & 255, (packed >> 8) & 255, packed & 255], dim=-1).to(torch.uint8)

    def _observation(self) -> dict[str, torch.Tensor]:
        target = torch.nn.functional.one_hot(self.target_index, len(self.config.target_sensors)).to(torch.float32)
        return {"image": self.render_agent(), "target": target}

    def sensor_values(self) -> torch.Tensor:
        """(W, S) noise-free readings, summed per sensor and clamped to its bounds."""
        raw = torch.stack([self.sensordata[:, adr].sum(dim=1) for adr in self._sensor_adr], dim=1)
        return torch.clamp(raw, self.sensor_bounds[:, 0], self.sensor_bounds[:, 1])

    def sensor_locations(self) -> torch.Tensor:
        """(W, S, 3) joint anchor or mean touch-site position of each sensor."""
        locs = []
        for spec in self.sensors.specs:
            locs.append(self.xanchor[:, spec.joint_id] if spec.joint_id >= 0 else self.site_xpos[:, list(spec.site_ids)].mean(dim=1))
        return torch.stack(locs, dim=1)

    def _info(self) -> dict[str, Any]:
        true = self.sensor_values()
        noisy = true
        if self.config.sensor_noise_alpha > 0.0:
            noise = torch.randn(true.shape, generator=self.generator, device=self.device) * self._sigma
            noisy = torch.clamp(true + noise, self.sensor_bounds[:, 0], self.sensor_bounds[:, 1])
        cam = self.ids.camera
        cam_pos, cam_xmat = self.cam_xpos[:, cam], self.cam_xmat[:, cam]
        W = self.num_envs
        target_loc = self.sensor_locations()[torch.arange(W, device=self.device), self.target_index]
        uv, visible = project_batched(self.geometry, cam_pos, cam_xmat, target_loc[:, None])
        _, hand_vis = project_batched(self.geometry, cam_pos, cam_xmat, self.xpos[:, self._key_bodies])
        return {
            "sensors": noisy,
            "sensors_true": true,
            "target_index": self.target_index.clone(),
            "cambot_qpos": self.qpos[:, self._cambot_qpos].clone(),
            "camera_pos": cam_pos.clone(),
            "camera_xmat": cam_xmat.reshape(W, 9).clone(),
            "target_pos": target_loc.clone(),
            "target_uv": uv[:, :, 0],
            "target_visible": visible[:, :, 0],
            "hand_in_view": hand_vis[:, 0].any(dim=-1),
            "time": self.time.clone(),
        }

    # -- parity with the CPU environment -------------------------------------------

    def load_world(self, world: int, task: LookAtTask) -> None:
        """Copy the physical state of a CPU :class:`LookAtTask` into world ``world``:
        joint state, controls, props, lights, occluder, the hand driver's curve and the
        target. The other worlds keep theirs; used to compare the two backends."""
        m, d, ids, w = task.model, task.data, task.ids, world
        f = lambda x: torch.as_tensor(np.asarray(x), dtype=torch.float32, device=self.device)  # noqa: E731
        self.qpos[w], self.qvel[w], self.ctrl[w] = f(d.qpos), f(d.qvel), f(d.ctrl)
        self.qacc_warmstart[w] = f(d.qacc_warmstart)
        self.mocap_pos[w], self.mocap_quat[w] = f(d.mocap_pos), f(d.mocap_quat)
        self.time[w] = float(d.time)
        for g in (ids.box_geom, ids.occluder_geom):
            if g >= 0:
                self.geom_size[w, g], self.geom_rbound[w, g] = f(m.geom_size[g]), float(m.geom_rbound[g])
                self.geom_aabb[w, g] = f(m.geom_aabb[g].reshape(2, 3))
                self.geom_rgba[w, g] = f(m.geom_rgba[g])
        self.light_dir[w], self.light_diffuse[w] = f(m.light_dir), f(m.light_diffuse)
        self.driver.keypoints[w] = f(task.driver.keypoints)
        self.driver.target[w] = f(task.driver.target)
        self.driver.time = task.driver.time
        self.target_index[w] = task.target_index
        self.step_count = task.step_count
        self._needs_reset = False
        self._launch(self._mjw.forward)

    def close(self, **kwargs: Any) -> None:
        """Nothing to free explicitly: device arrays go with the object."""


def _look_at_quat_batched(position: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Batched :func:`looking.env.task._look_at_quat`: (W, 3) positions -> (W, 4) wxyz."""
    z = target - position
    z = z / z.norm(dim=-1, keepdim=True)
    up = torch.tensor([0.0, 0.0, 1.0], device=position.device).expand_as(z).clone()
    up[z[:, 2].abs() >= 0.99] = torch.tensor([0.0, 1.0, 0.0], device=position.device)
    x = torch.linalg.cross(up, z)
    x = x / x.norm(dim=-1, keepdim=True)
    y = torch.linalg.cross(z, x)
    mat = torch.stack([x, y, z], dim=-1).to(torch.float64).cpu().numpy()  # columns x, y, z
    quat = np.zeros((len(mat), 4))
    for i, r in enumerate(mat):
        mujoco.mju_mat2Quat(quat[i], r.reshape(-1))
    return torch.as_tensor(quat, dtype=torch.float32, device=position.device)
