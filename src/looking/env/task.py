"""The look-at task: reset randomization, action to camera-bot velocities, observation, info.

Knows nothing of networks or of gymnasium (see :mod:`looking.env.gym`); all randomness
comes from the generator passed to :meth:`LookAtTask.reset` and
:meth:`LookAtTask.step`, so a seed fixes everything.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from looking.config import EnvConfig
from looking.env.camera import CameraGeometry, SceneRenderer
from looking.env.driver import PerlinDriver
from looking.env.reset import reset_pose
from looking.env.scene import (
    FLOOR_GROUP,
    MARKER_GROUP,
    OUT_OF_SCENE,
    PROP_GROUP,
    build_scene,
    hold_in_range,
    set_box_size,
)
from looking.env.sensors import SensorNoise, SensorReader, build_registry, resolve
from looking.env.subjects import subject_for

#: Seconds of physics after a reset, with the hand holding its pose, so that the
#: coupled finger joints and any contact with the box settle before the first frame.
SETTLE_SECONDS = 0.05


def _look_at_quat(position: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Quaternion of a frame at ``position`` whose +z faces ``target`` and +y is as up as possible."""
    z = target - position
    z /= np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.99 else np.array([0.0, 1.0, 0.0])
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.stack([x, y, z], axis=1).reshape(-1))
    return quat


def spherical_to_cartesian(center: np.ndarray, azimuth: float, elevation: float, distance: float) -> np.ndarray:
    """Point at ``distance`` from ``center``: azimuth about world z from +x, elevation
    from the horizontal plane (0..pi passes over the top), the camera bot's convention."""
    return center + distance * np.array(
        [math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth), math.sin(elevation)]
    )


#: Where a hidden board goes (``LookAtTask.reset(hide_occluder=True)``): far below the floor,
#: out of every camera's view and of every line of sight.
HIDDEN_OCCLUDER_POS = (0.0, 0.0, -50.0)


class LookAtTask:
    """Physics, the subject's driver, sensors and cameras of one camera world."""

    def __init__(self, cfg: EnvConfig, fast_rendering: bool = True) -> None:
        self.cfg = cfg
        self.subject = subject_for(cfg)
        self.model, self.ids = build_scene(cfg, fast_rendering=fast_rendering)
        self.data = mujoco.MjData(self.model)
        self.registry = build_registry(self.model, self.subject)
        self.sensors = SensorReader(resolve(self.registry, cfg.target_sensors), self.model)
        self.noise = SensorNoise(self.sensors.bounds, cfg.sensor_noise_alpha)
        self.geometry = CameraGeometry.from_config(cfg.camera)
        ctrl_range = self.model.actuator_ctrlrange[self.ids.subject_actuators]
        self.driver = PerlinDriver(ctrl_range, cfg.hand_speed, cfg.hand_keypoint_dt, cfg.episode_seconds)
        self._servo = self.ids.servo_qpos >= 0
        timestep = self.model.opt.timestep
        self.substeps_per_control = max(1, int(round(cfg.hand_control_dt / timestep)))
        self.controls_per_step = max(1, int(round(cfg.control_dt / (self.substeps_per_control * timestep))))
        self._action_scale = np.asarray(cfg.cambot_max_velocity)
        self._renderer: SceneRenderer | None = None
        self.agent_option = mujoco.MjvOption()
        self.agent_option.geomgroup[:] = 0
        self.agent_option.geomgroup[[PROP_GROUP, FLOOR_GROUP]] = 1
        shown = self.subject.collision_groups if cfg.camera.render_geometry == "collision" else self.subject.visual_groups
        self.agent_option.geomgroup[list(shown)] = 1
        self.agent_option.sitegroup[:] = 0  # the 92 touch pads are sites: never draw them
        self.overview_option = mujoco.MjvOption()
        self.overview_option.geomgroup[:] = 0
        self.overview_option.geomgroup[[PROP_GROUP, FLOOR_GROUP, MARKER_GROUP, *self.subject.visual_groups]] = 1
        self.overview_option.sitegroup[:] = 0
        self.target_index = 0
        self.step_count = 0
        self._light_dir0 = self.model.light_dir[self.ids.lights].copy()

    # -- rendering ---------------------------------------------------------------

    @property
    def renderer(self) -> SceneRenderer:
        """The lazily created offscreen renderer."""
        if self._renderer is None:
            self._renderer = SceneRenderer(self.model)
        return self._renderer

    def render_agent(self, out: np.ndarray | None = None) -> np.ndarray:
        """The agent's view, (N, R, R, 3) uint8."""
        return self.renderer.render_scales(self.data, self.ids.camera, self.geometry, self.agent_option, out=out)

    def render_overview(self, width: int = 480, height: int = 360) -> np.ndarray:
        """Third-person view of the scene with the camera bot drawn; (H, W, 3) uint8."""
        return self.renderer.render_view(self.data, self.ids.overview_camera, width, height, self.overview_option)

    def close(self) -> None:
        """Free rendering resources."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- dynamics ----------------------------------------------------------------

    def reset(
        self,
        rng: np.random.Generator,
        target_index: int | None = None,
        reset_ranges: tuple[tuple[float, float], ...] | None = None,
        hide_occluder: bool = False,
    ) -> None:
        """Randomize the subject's pose, camera bot, box, lights, occluder and the target sensor.
        ``reset_ranges``: the camera bot's four reset ranges for this episode instead of the
        config's (the reset curriculum); the same draws either way. ``hide_occluder``: draw
        the board as always, then move it far below the scene, so the episode is the one it
        would have been with the board, without it (figure 9's control)."""
        m, d, ids, cfg = self.model, self.data, self.ids, self.cfg
        mujoco.mj_resetData(m, d)
        lo, hi = ids.subject_joint_ranges[:, 0], ids.subject_joint_ranges[:, 1]
        d.qpos[ids.subject_qpos] = rng.uniform(lo, hi)
        d.qpos[ids.cambot_qpos] = reset_pose(rng, cfg.cambot_reset_ranges if reset_ranges is None else reset_ranges, cfg.camera_pose)
        # Box: where the subject declares (the hand's: above the palm, where curling fingers
        # reach it); drawn for every subject so that the draws after it are the same.
        box_lo, box_hi = ids.box_offset.tolist()
        offset = np.array([rng.uniform(box_lo[k], box_hi[k]) for k in range(3)])
        box_pos = ids.center + offset if ids.box_in_scene else np.array(OUT_OF_SCENE)
        half = rng.uniform(*cfg.box_size_range, size=3)
        set_box_size(m, ids.box_geom, half)
        d.mocap_pos[ids.box_mocap] = box_pos
        yaw = rng.uniform(-math.pi, math.pi)
        d.mocap_quat[ids.box_mocap] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        if cfg.randomize_lighting:
            for light in ids.lights:
                direction = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), -rng.uniform(0.5, 1.5)])
                m.light_dir[light] = direction / np.linalg.norm(direction)
                m.light_diffuse[light] = rng.uniform(0.3, 0.7)
        if ids.occluder_mocap >= 0:
            self._place_occluder(rng)
            if hide_occluder:
                d.mocap_pos[ids.occluder_mocap] = HIDDEN_OCCLUDER_POS
        self.target_index = int(rng.integers(len(cfg.target_sensors))) if target_index is None else int(target_index)
        if not 0 <= self.target_index < len(cfg.target_sensors):
            raise ValueError(f"target_index={self.target_index} is out of range; allowed [0, {len(cfg.target_sensors) - 1}]")
        # A position servo starts at its joint's drawn position (it holds the pose); any other
        # actuator at zero (clipped into its range).
        ctrl0 = np.where(self._servo, d.qpos[np.maximum(ids.servo_qpos, 0)], 0.0)
        d.ctrl[ids.subject_actuators] = self.driver.reset(rng, ctrl0)
        d.ctrl[ids.cambot_actuators] = 0.0
        mujoco.mj_step(m, d, nstep=max(1, int(round(SETTLE_SECONDS / m.opt.timestep))))
        d.qvel[ids.cambot_dof] = 0.0
        d.time = 0.0
        mujoco.mj_forward(m, d)
        if cfg.yaw_control == "look_at_hand":
            self._point_at_hand()
        self.step_count = 0

    def _point_at_hand(self) -> None:
        """Set the yaw joint so that the camera faces the subject's current centre (the mean
        of its key bodies), projected on the yaw plane: the camera looks along -x of the
        yaw body, which turns about the parent's z (see scene.py)."""
        m, d, ids = self.model, self.data, self.ids
        yaw_qpos, yaw_dof = ids.cambot_qpos[3], ids.cambot_dof[3]
        parent = m.body_parentid[m.joint("cambot:yaw").bodyid[0]]
        v = d.xmat[parent].reshape(3, 3).T @ (d.xpos[ids.key_bodies].mean(axis=0) - d.xpos[parent])
        d.qpos[yaw_qpos] = math.atan2(-v[1], -v[0])
        d.qvel[yaw_dof] = 0.0
        # Positions and cameras only: a full mj_forward would also recompute the sensors,
        # so Geometric would read them one physics step later than every other method.
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)

    def _place_occluder(self, rng: np.random.Generator) -> None:
        """The board of paper 4.7: random size and colour, placed around the hand, facing it."""
        m, d, ids, cfg = self.model, self.data, self.ids, self.cfg
        width, height = rng.uniform(*cfg.occluder_size_range, size=2)
        m.geom_size[ids.occluder_geom] = [width / 2, height / 2, 0.005]
        m.geom_rbound[ids.occluder_geom] = float(np.linalg.norm(m.geom_size[ids.occluder_geom]))
        m.geom_rgba[ids.occluder_geom] = np.concatenate([rng.uniform(0.0, 1.0, size=3), [1.0]])
        az = rng.uniform(-math.pi, math.pi)
        el = rng.uniform(0.0, math.pi)
        dist = rng.uniform(*cfg.occluder_distance_range)
        pos = spherical_to_cartesian(ids.center, az, el, dist)
        d.mocap_pos[ids.occluder_mocap] = pos
        d.mocap_quat[ids.occluder_mocap] = _look_at_quat(pos, ids.center)

    def step(self, action: np.ndarray) -> None:
        """Apply one agent action for ``control_dt`` seconds while the hand writhes."""
        m, d, ids = self.model, self.data, self.ids
        d.ctrl[ids.cambot_actuators] = np.clip(action, -1.0, 1.0) * self._action_scale
        dt = self.substeps_per_control * m.opt.timestep
        for _ in range(self.controls_per_step):
            d.ctrl[ids.subject_actuators] = self.driver.step(dt)
            mujoco.mj_step(m, d, nstep=self.substeps_per_control)
            hold_in_range(d.qpos, d.qvel, ids)
        if self.cfg.yaw_control == "look_at_hand":
            self._point_at_hand()
        self.step_count += 1

    # -- readings ----------------------------------------------------------------

    def sensor_values(self) -> np.ndarray:
        """(S,) noise-free readings of the configured sensors."""
        return self.sensors.read(self.data)

    def board_blocks(self, cam_pos: np.ndarray, point: np.ndarray) -> bool:
        """Whether the occluding board (section 4.7) crosses the line of sight from the
        camera at ``cam_pos`` to ``point``: the segment meets the board's face rectangle.
        False without a board. Only the board counts (the hand's own links are not tested),
        and ``target_visible`` does not count it: together they say whether the target is
        seen."""
        m, d, g = self.model, self.data, self.ids.occluder_geom
        if self.ids.occluder_mocap < 0 or g < 0:
            return False
        rot = d.geom_xmat[g].reshape(3, 3)  # the board's axes: x, y along its face, z its normal
        a, b = (np.array([cam_pos, point], dtype=float) - d.geom_xpos[g]) @ rot  # both ends in the board's frame
        if a[2] * b[2] > 0 or a[2] == b[2]:
            return False  # both on one side of its plane (or along it)
        hit = a + (b - a) * (a[2] / (a[2] - b[2]))
        half = m.geom_size[g]
        return bool(abs(hit[0]) <= half[0] and abs(hit[1]) <= half[1])

    def info(self, sensors: np.ndarray, sensors_true: np.ndarray) -> dict[str, Any]:
        """Everything an analysis needs about the current state (never seen by the agent)."""
        d, ids = self.data, self.ids
        cam_pos = d.cam_xpos[ids.camera].copy()
        cam_xmat = d.cam_xmat[ids.camera].copy()
        target_loc = self.sensors.locations(d)[self.target_index]
        uv, visible = self.geometry.project(cam_pos, cam_xmat, target_loc[None])
        _, hand_vis = self.geometry.project(cam_pos, cam_xmat, d.xpos[ids.key_bodies])
        occluded = self.board_blocks(cam_pos, target_loc)
        return {
            "sensors": sensors.astype(np.float32),
            "sensors_true": sensors_true.astype(np.float32),
            "sensor_bounds": self.sensors.bounds.astype(np.float32),
            "target_index": self.target_index,
            "target_name": self.cfg.target_sensors[self.target_index],
            "cambot_qpos": d.qpos[ids.cambot_qpos].astype(np.float32),
            "camera_pos": cam_pos.astype(np.float32),
            "camera_xmat": cam_xmat.astype(np.float32),
            "target_pos": target_loc.astype(np.float32),
            "target_uv": uv[:, 0].astype(np.float32),
            "target_visible": visible[:, 0].copy(),
            "target_occluded": occluded,
            "hand_in_view": bool(hand_vis[0].any()),
            "time": float(d.time),
        }
