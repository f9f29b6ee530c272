"""Property tests of the camera world (in the spirit of dm_control's suite tests)."""

from __future__ import annotations

import dataclasses
import math

import gymnasium
import mujoco
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import looking
from looking.config import CameraConfig, EnvConfig
from looking.env.camera import CameraGeometry
from looking.env.driver import PerlinDriver
from looking.env.gym import ENV_ID, LookAtEnv
from looking.env.scene import CAMBOT_RANGES, PROP_GROUP
from looking.env.sensors import SensorNoise
from looking.env.task import LookAtTask
from looking.presets import PRESETS

CAMERAS = ["foveal", "conventional"]


@pytest.fixture(scope="module", params=CAMERAS)
def env(request):
    e = LookAtEnv(EnvConfig(camera=CameraConfig(kind=request.param)))
    yield e
    e.close()


def _rollout(env: LookAtEnv, seed: int, steps: int):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    frames, infos = [obs], [info]
    for _ in range(steps):
        obs, _, _, _, info = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        frames.append(obs)
        infos.append(info)
    return frames, infos


def test_determinism_bit_identical(env):
    a_obs, a_info = _rollout(env, seed=3, steps=8)
    b_obs, b_info = _rollout(env, seed=3, steps=8)
    for oa, ob in zip(a_obs, b_obs):
        assert np.array_equal(oa["image"], ob["image"]) and np.array_equal(oa["target"], ob["target"])
    for ia, ib in zip(a_info, b_info):
        for key in ia:
            assert np.array_equal(np.asarray(ia[key]), np.asarray(ib[key])), key
    c_obs, _ = _rollout(env, seed=4, steps=1)
    assert not np.array_equal(a_obs[1]["image"], c_obs[1]["image"])


def test_check_env_and_registry():
    e = gymnasium.make(ENV_ID, camera="conventional")
    check_env(e.unwrapped, skip_render_check=True)
    e.close()
    f = looking.make_env(EnvConfig())
    check_env(f, skip_render_check=True)
    f.close()


def test_spec_conformance_and_truncation(env):
    obs, info = env.reset(seed=0)
    n = env.config.camera.scales
    assert obs["image"].shape == (n, 21, 21, 3) and obs["image"].dtype == np.uint8
    assert obs["target"].dtype == np.float32 and obs["target"].sum() == 1.0
    assert set(obs) == {"image", "target"}  # the agent sees nothing else
    for t in range(1, 61):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        assert reward == 0.0 and not terminated
        assert truncated == (t == 60)
    # Observations must not share memory with later ones.
    img = obs["image"].copy()
    env.reset(seed=1)
    assert np.array_equal(img, obs["image"])
    for key in (
        "sensors",
        "sensor_bounds",
        "target_index",
        "cambot_qpos",
        "camera_pos",
        "camera_xmat",
        "target_uv",
        "target_visible",
        "hand_in_view",
    ):
        assert key in info
    assert info["target_uv"].shape == (n, 2) and info["target_visible"].shape == (n,)
    lo, hi = info["sensor_bounds"][:, 0], info["sensor_bounds"][:, 1]
    assert np.all(info["sensors"] >= lo) and np.all(info["sensors"] <= hi)


def test_reset_randomization():
    cfg = EnvConfig()
    task = LookAtTask(cfg)
    poses, boxes, targets = [], [], []
    for seed in range(40):
        task.reset(np.random.default_rng(seed))
        poses.append(task.data.qpos[task.ids.cambot_qpos].copy())
        boxes.append(task.model.geom_size[task.ids.box_geom].copy())
        targets.append(task.target_index)
    poses = np.array(poses)
    assert len({tuple(p) for p in poses.round(6)}) == 40
    assert cfg.cambot_reset_ranges[3] == pytest.approx((-math.pi / 2, math.pi / 2))  # the paper's "out of view half the time"
    for j, (lo, hi) in enumerate(cfg.cambot_reset_ranges):
        assert poses[:, j].min() >= lo - 1e-3 and poses[:, j].max() <= hi + 1e-3
        assert poses[:, j].max() - poses[:, j].min() > 0.5 * (hi - lo)  # covers the range
    assert len({tuple(b) for b in np.array(boxes).round(6)}) == 40
    assert set(targets) == set(range(5))
    task.close()


def test_hand_in_view_about_half_the_time():
    """Paper 4.1: the random yaw puts the hand entirely out of view half the time.

    Measured over 1,200 resets of the conventional 90-degree camera (docs/environment.md):
    any key body of the hand in view about 56 %, the wrist about 50 % (s.e. 0.014).
    """
    task = LookAtTask(EnvConfig(camera=CameraConfig(kind="conventional"), target_sensors=("wrist_flexion",)))
    any_body, wrist = [], []
    for seed in range(1200):
        task.reset(np.random.default_rng(seed))
        info = task.info(task.sensor_values(), task.sensor_values())
        any_body.append(info["hand_in_view"])
        wrist.append(bool(info["target_visible"][0]))
    assert 0.49 <= np.mean(any_body) <= 0.63, np.mean(any_body)
    assert 0.43 <= np.mean(wrist) <= 0.57, np.mean(wrist)
    task.close()


def test_reset_ranges_are_configurable_and_validated():
    cfg = EnvConfig(reset_azimuth=(0.1, 0.2), reset_elevation=(0.5, 0.6), reset_distance=(0.3, 0.4), reset_yaw=(0.0, 0.0))
    task = LookAtTask(cfg)
    for seed in range(20):
        task.reset(np.random.default_rng(seed))
        q = task.data.qpos[task.ids.cambot_qpos]
        for j, (lo, hi) in enumerate(cfg.cambot_reset_ranges):
            assert lo - 1e-3 <= q[j] <= hi + 1e-3, (j, q[j])
    task.close()
    for name, bad in (("azimuth", (-4.0, 0.0)), ("elevation", (1.0, 0.5)), ("distance", (0.1, 0.5)), ("yaw", (0.0, float("nan")))):
        with pytest.raises(ValueError, match=f"EnvConfig.reset_{name}="):
            EnvConfig(**{f"reset_{name}": bad})


def _step_many(task: LookAtTask, action: np.ndarray, steps: int) -> np.ndarray:
    qs = []
    for _ in range(steps):
        task.step(action)
        qs.append(task.data.qpos[task.ids.cambot_qpos].copy())
    return np.array(qs)


def test_azimuth_action_direction_and_limits():
    task = LookAtTask(EnvConfig())
    task.reset(np.random.default_rng(0))
    task.data.qpos[task.ids.cambot_qpos] = [0.0, 1.0, 1.0, 0.0]
    mujoco.mj_forward(task.model, task.data)
    q = _step_many(task, np.array([1.0, 0.0, 0.0, 0.0]), 5)
    assert q[-1, 0] > 0.5 and abs(q[-1, 1] - 1.0) < 0.05  # azimuth grew, elevation stayed
    q = _step_many(task, np.array([-1.0, 0.0, 0.0, 0.0]), 10)
    assert q[-1, 0] < q[0, 0]
    # Saturating actions push every joint against both of its limits.
    for sign in (1.0, -1.0):
        q = _step_many(task, np.full(4, sign), 60)
        for j, (lo, hi) in enumerate(CAMBOT_RANGES):
            tol = 0.02 * (hi - lo)
            assert q[:, j].min() >= lo - tol and q[:, j].max() <= hi + tol, (j, q[:, j].min(), q[:, j].max())
            assert abs(q[-1, j] - (hi if sign > 0 else lo)) < 2 * tol  # it reached the limit
    task.close()


def test_hand_motion_does_not_depend_on_the_camera():
    """The paired design of every table: the same seed gives the same hand, bit for bit, whether
    the camera holds still, slams into its range's ends, or is servoed at the hand
    (Geometric). Both the physics (the hand's joints) and the readings (the sensors, read at
    the same moment in every method) are compared, over whole episodes (seeds 2 and 7 reach a
    bound and diverged before 2026-12-23)."""
    base = PRESETS["cpu-paper"].env

    def episode(cfg: EnvConfig, policy: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
        env = LookAtEnv(cfg)
        env.render_observation = False  # the physics and the readings are what is compared
        env.reset(seed=seed, options={"target_index": 0})
        rng = np.random.default_rng(seed)
        qpos, sensors, at_bound = [], [], 0
        for _ in range(cfg.steps_per_episode):
            action = np.zeros(4) if policy == "still" else np.sign(rng.uniform(-1, 1, 4))
            _, _, _, _, info = env.step(action.astype(np.float32))
            qpos.append(env.task.data.qpos[env.task.ids.subject_qpos].copy())
            sensors.append(info["sensors"])
            q = info["cambot_qpos"]
            at_bound += int(any(abs(q[j] - b) < 1e-6 for j, r in enumerate(CAMBOT_RANGES) for b in r))
        env.close()
        if policy == "slam":
            assert at_bound > 0  # the test exercises the range's ends
        return np.array(qpos), np.array(sensors)

    for seed in (2, 7):
        still = episode(base, "still", seed)
        for cfg, policy in ((base, "slam"), (base.replace(yaw_control="look_at_hand"), "still")):
            other = episode(cfg, policy, seed)
            np.testing.assert_array_equal(still[0], other[0])
            np.testing.assert_array_equal(still[1], other[1])


def test_epsilon_greedy_replaces_a_share_of_exploring_actions_with_uniform_ones():
    """AgentConfig.epsilon: with probability epsilon an exploring action is uniform in
    [-1, 1]^4, otherwise the policy's own; evaluation (explore=False) never is; epsilon 0 draws
    nothing (runs without it are unchanged); single and batched actors alike, repeatable."""
    from looking.nets.heads import Agent
    from looking.training.actor import Actor, BatchedActor

    torch.manual_seed(0)
    agent = Agent(in_channels=6, resolution=21, num_targets=5, num_atoms=11, torso_channels=(8, 8), policy_hidden=(16,), critic_hidden=(16,))
    torch.nn.init.normal_(agent.policy.net[-1].weight, std=0.5)
    frame = np.random.default_rng(0).integers(0, 255, (1, 21, 21, 3), dtype=np.uint8)
    obs = {"image": frame, "target": np.eye(5, dtype=np.float32)[1]}

    def play(epsilon: float, explore: bool, n: int = 1000) -> tuple[np.ndarray, np.ndarray, np.random.Generator]:
        rng = np.random.default_rng(7)
        actor = Actor(agent, 5, 0.0, rng, epsilon=epsilon)
        actor.begin_episode(obs)
        return np.array([actor.act(obs, explore=explore) for _ in range(n)]), actor.act(obs, explore=False), rng

    acts, greedy, _ = play(0.3, explore=True)
    replaced = ~np.all(np.isclose(acts, greedy, atol=1e-6), axis=1)
    assert 0.25 < replaced.mean() < 0.35  # 0.3 +- 3.5 sd at 1,000 steps
    uniform = acts[replaced]
    assert np.all(np.abs(uniform) <= 1.0) and abs(np.abs(uniform).mean() - 0.5) < 0.03  # E|U(-1, 1)| = 0.5
    np.testing.assert_array_equal(play(0.3, explore=True)[0], acts)  # repeats under its generator
    acts, greedy, _ = play(1.0, explore=False, n=50)
    assert np.allclose(acts, greedy)
    acts, greedy, rng = play(0.0, explore=True, n=50)
    assert np.allclose(acts, greedy) and rng.random() == np.random.default_rng(7).random()  # nothing drawn

    worlds = 2000
    images = np.repeat(frame[None], worlds, axis=0)
    targets = np.tile(obs["target"], (worlds, 1))

    def play_batched(seed: int) -> torch.Tensor:
        actor = BatchedActor(agent, sigma=0.0, generator=torch.Generator().manual_seed(seed), epsilon=0.3)
        actor.begin_episode({"image": images})
        return actor.act({"image": images, "target": targets})

    batched = play_batched(0)
    share = (~torch.isclose(batched, torch.as_tensor(greedy).float(), atol=1e-5).all(dim=1)).float().mean().item()
    assert 0.26 < share < 0.34
    assert torch.equal(play_batched(0), batched)


def test_annealed_exploration_noise_follows_the_policy_s_learner_update():
    """AgentConfig.sigma_final: the noise's std goes linearly from sigma to sigma_final between
    the anneal's two learner updates (known values), and a run's training actor takes each
    episode's std from the update of the policy playing it: at sigma_final 0 an exploring
    episode from the anneal's end on acts as the noise-free policy, and draws nothing."""
    from looking.config import AgentConfig, RunConfig
    from looking.nets.heads import Agent
    from looking.training.actor import training_actor

    cfg = AgentConfig(sigma=0.3, sigma_final=0.1, sigma_anneal_from_updates=100, sigma_anneal_until_updates=300)
    assert [cfg.sigma_at(u) for u in (0, 100, 200, 300, 10_000)] == pytest.approx([0.3, 0.3, 0.2, 0.1, 0.1])
    assert AgentConfig(sigma=0.3).sigma_at(10_000) == 0.3  # no anneal: D4PG's constant noise

    torch.manual_seed(0)
    agent = Agent(in_channels=6, resolution=21, num_targets=5, num_atoms=11, torso_channels=(8, 8), policy_hidden=(16,), critic_hidden=(16,))
    frame = np.random.default_rng(0).integers(0, 255, (1, 21, 21, 3), dtype=np.uint8)
    obs = {"image": frame, "target": np.eye(5, dtype=np.float32)[1]}
    run = RunConfig(agent=AgentConfig(sigma=0.3, sigma_final=0.0, sigma_anneal_from_updates=0, sigma_anneal_until_updates=10))
    rng = np.random.default_rng(3)
    actor = training_actor(agent, run, rng)
    actor.begin_episode(obs, version=5)
    assert actor.sigma == pytest.approx(0.15)
    noisy = actor.act(obs, explore=True)
    actor.begin_episode(obs, version=10)
    assert actor.sigma == 0.0
    state = rng.bit_generator.state
    np.testing.assert_array_equal(actor.act(obs, explore=True), actor.act(obs, explore=False))
    assert rng.bit_generator.state == state and not np.array_equal(noisy, actor.act(obs, explore=False))
    # a training episode sets it from its version
    from looking.presets import PRESETS
    from looking.training.actor import run_episode

    smoke = PRESETS["smoke"]
    env = LookAtEnv(smoke.env.replace(camera=CameraConfig(kind="conventional", resolution=21), episode_seconds=0.4))  # the agent's input
    try:
        env.reset(seed=0)
        actor = training_actor(agent, dataclasses.replace(smoke, agent=run.agent), np.random.default_rng(3))
        run_episode(env, actor, explore=True, version=5)
        assert actor.sigma == pytest.approx(0.15)
    finally:
        env.close()


def test_inertia_not_a_dead_band_keeps_brownian_and_untrained_actions_small():
    """Paper 4.2.1: Brownian actions hardly move the high-inertia camera bot. Over an episode,
    an untrained agent's deterministic policy and N(0, 0.3) actions move each joint much
    less than saturated actions do; and with no dead band small actions still move it,
    in proportion (the critic gets a slope where an untrained policy acts)."""
    from looking.learner import build_networks
    from looking.training.actor import Actor

    cfg = EnvConfig()
    env = LookAtEnv(cfg)
    task = env.task
    torch.manual_seed(0)
    demo = PRESETS["cpu-demo"]  # its small networks, for the paper's five targets (so no per-wrist contrast)
    _, agent = build_networks(dataclasses.replace(demo, env=cfg, agent=dataclasses.replace(demo.agent, reward_contrast=())))
    actor = Actor(agent, len(cfg.target_sensors), 0.0, np.random.default_rng(0))
    rng = np.random.default_rng(0)
    q0 = np.array([0.0, 1.5, 1.0, 0.0])
    steps = cfg.steps_per_episode

    def moved(policy: str, seed: int) -> np.ndarray:
        obs, _ = env.reset(seed=seed)
        task.data.qpos[task.ids.cambot_qpos] = q0
        mujoco.mj_forward(task.model, task.data)
        obs = env._observation()
        actor.begin_episode(obs)
        for _ in range(steps):
            if policy == "agent":
                action = actor.act(obs, explore=False)
            elif policy == "noise":
                action = np.clip(rng.normal(0.0, 0.3, 4), -1, 1)
            else:
                action = np.full(4, 1.0 if seed % 2 else -1.0)
            obs, *_ = env.step(action)
        return np.abs(task.data.qpos[task.ids.cambot_qpos] - q0)

    full = np.mean([moved("full", s) for s in range(4)], axis=0)
    for policy in ("agent", "noise"):
        ratio = np.mean([moved(policy, s) for s in range(4)], axis=0) / full
        assert np.all(ratio < 0.25), (policy, ratio)
    # No dead band: 0.05 and 0.1 move the azimuth 1:2 (a dead band of 0.2 swallowed both).
    small = []
    for a in (0.05, 0.1):
        env.reset(seed=0)
        task.data.qpos[task.ids.cambot_qpos] = q0
        mujoco.mj_forward(task.model, task.data)
        q = _step_many(task, np.array([a, 0.0, 0.0, 0.0]), 10)
        small.append(q[-1, 0] - q0[0])
    assert small[0] > 0.05 and small[1] / small[0] == pytest.approx(2.0, rel=0.05), small
    env.close()


def test_foveal_scales_nest():
    """Scale k equals scale k-1's central half at twice the resolution."""
    res = 40
    task = LookAtTask(EnvConfig(camera=CameraConfig(resolution=res)))
    task.reset(np.random.default_rng(2))
    task.data.qpos[task.ids.cambot_qpos] = [0.9, 0.6, 0.35, 0.0]
    mujoco.mj_forward(task.model, task.data)
    img = task.render_agent().astype(float)
    q = res // 4
    for k in range(1, img.shape[0]):
        down = img[k].reshape(res // 2, 2, res // 2, 2, 3).mean(axis=(1, 3))
        errs = np.array(
            [
                [np.abs(down - img[k - 1, q + dy : q + dy + res // 2, q + dx : q + dx + res // 2]).mean() for dx in range(-2, 3)]
                for dy in range(-2, 3)
            ]
        )
        contrast = np.abs(img[k - 1] - img[k - 1].mean()).mean()
        # The best alignment is exactly the centre, and it is a close match (aliasing of
        # the unfiltered floor texture keeps it from being exact).
        assert np.unravel_index(errs.argmin(), errs.shape) == (2, 2), (k, errs.round(1))
        assert errs[2, 2] < 0.5 * contrast, (k, errs[2, 2], contrast)
    task.close()


def test_fovea_offset_moves_narrow_scales():
    geom = CameraGeometry.from_config(CameraConfig(fovea_offset=0.5))
    assert geom.centers[0] == 0 and np.allclose(geom.centers[1:], 0.5 * geom.half_widths[0])
    # A point straight ahead sits left of the shifted fovea's centre.
    uv, vis = geom.project(np.zeros(3), np.eye(3), np.array([[0.0, 0.0, -1.0]]))
    assert uv[0, 0, 0] == 0 and np.all(uv[1:, 0, 0] < 0)
    assert vis[0, 0] and not vis[-1, 0]


@pytest.mark.parametrize("kind,offset", [("foveal", 0.0), ("foveal", 0.5), ("conventional", 0.0)])
def test_projection_matches_render(kind, offset):
    """The projected location of a sensor agrees with where a marker there is drawn."""
    res = 161
    task = LookAtTask(
        EnvConfig(camera=CameraConfig(kind=kind, resolution=res, num_scales=3, fovea_offset=offset), target_sensors=("wrist_flexion",))
    )
    task.reset(np.random.default_rng(5))
    task.data.qpos[task.ids.cambot_qpos] = [0.7, 0.8, 0.6, 0.02]
    mujoco.mj_forward(task.model, task.data)
    point = task.sensors.locations(task.data)[0]
    # Move the box (a prop) onto the sensor, small, and draw only the props.
    task.model.geom_size[task.ids.box_geom] = [0.004, 0.004, 0.004]
    task.data.mocap_pos[task.ids.box_mocap] = point
    mujoco.mj_forward(task.model, task.data)
    task.agent_option.geomgroup[:] = 0
    task.agent_option.geomgroup[PROP_GROUP] = 1
    img = task.render_agent().astype(float)
    info = task.info(task.sensor_values(), task.sensor_values())
    for k in range(img.shape[0]):
        background = np.median(img[k].reshape(-1, 3), axis=0)
        mask = np.abs(img[k] - background).sum(-1) > 30
        if not info["target_visible"][k]:
            continue
        assert mask.sum() > 0, k
        rows, cols = np.nonzero(mask)
        u_px = (info["target_uv"][k, 0] + 1) / 2 * res
        v_px = (info["target_uv"][k, 1] + 1) / 2 * res
        assert abs(cols.mean() + 0.5 - u_px) < 2.0 and abs(rows.mean() + 0.5 - v_px) < 2.0, (
            k,
            cols.mean(),
            u_px,
            rows.mean(),
            v_px,
        )
    assert info["target_visible"][0]
    task.close()


def test_noise_statistics():
    bounds = np.array([[-1.0, 1.0], [0.0, 40.0]])
    rng = np.random.default_rng(0)
    for alpha in (0.05, 0.1, 0.2):
        noise = SensorNoise(bounds, alpha)
        values = np.array([0.0, 20.0])
        samples = np.array([noise(values, rng) for _ in range(20000)])
        expected = alpha * (bounds[:, 1] - bounds[:, 0]) / 2
        assert np.allclose(samples.std(axis=0), expected, rtol=0.05)
        assert np.allclose(samples.mean(axis=0), values, atol=4 * expected / math.sqrt(20000) + 1e-9)
    clamped = np.array([SensorNoise(bounds, 1.0)(np.array([0.99, 39.0]), rng) for _ in range(2000)])
    assert np.all(clamped >= bounds[:, 0]) and np.all(clamped <= bounds[:, 1])
    assert np.array_equal(SensorNoise(bounds, 0.0)(np.array([0.3, 2.0]), rng), [0.3, 2.0])


def test_env_noise_applies_within_bounds():
    e = LookAtEnv(EnvConfig(sensor_noise_alpha=0.1))
    _, info = e.reset(seed=0)
    for _ in range(3):
        _, _, _, _, info = e.step(np.zeros(4))
    assert not np.allclose(info["sensors"], info["sensors_true"])
    assert np.all(info["sensors"] >= info["sensor_bounds"][:, 0]) and np.all(info["sensors"] <= info["sensor_bounds"][:, 1])
    e.close()


def test_occluder_ranges_and_facing():
    cfg = EnvConfig(occluder=True)
    task = LookAtTask(cfg)
    for seed in range(25):
        task.reset(np.random.default_rng(seed))
        pos = task.data.mocap_pos[task.ids.occluder_mocap]
        offset = pos - task.ids.center
        dist = np.linalg.norm(offset)
        assert cfg.occluder_distance_range[0] - 1e-9 <= dist <= cfg.occluder_distance_range[1] + 1e-9
        assert offset[2] >= -1e-9  # elevation in [0, pi]: never below the hand
        w, h = 2 * task.model.geom_size[task.ids.occluder_geom][:2]
        assert 0.5 <= w <= 1.0 and 0.5 <= h <= 1.0
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, task.data.mocap_quat[task.ids.occluder_mocap])
        normal = mat.reshape(3, 3)[:, 2]
        assert np.dot(normal, -offset / dist) > 0.999  # the board faces the hand
    task.close()


def test_a_hidden_board_leaves_the_episode_as_it_was_without_the_board_in_the_way():
    """reset(hide_occluder=True) draws the board as always (the same random stream, so the
    same hand, camera and later episodes) and then moves it out of every line of sight."""
    from looking.env.task import HIDDEN_OCCLUDER_POS

    shown, hidden = LookAtTask(EnvConfig(occluder=True)), LookAtTask(EnvConfig(occluder=True))
    for seed in range(4):
        rng_a, rng_b = np.random.default_rng(seed), np.random.default_rng(seed)
        shown.reset(rng_a)
        hidden.reset(rng_b, hide_occluder=True)
        assert rng_a.bit_generator.state == rng_b.bit_generator.state
        np.testing.assert_array_equal(shown.data.qpos, hidden.data.qpos)
        np.testing.assert_array_equal(hidden.data.mocap_pos[hidden.ids.occluder_mocap], HIDDEN_OCCLUDER_POS)
        board = shown.data.geom_xpos[shown.ids.occluder_geom]
        behind = shown.ids.center + 2.0 * (board - shown.ids.center)
        assert shown.board_blocks(behind, shown.ids.center) and not hidden.board_blocks(behind, hidden.ids.center)
    shown.close()
    hidden.close()
    env = LookAtEnv(EnvConfig(occluder=True))
    _, info = env.reset(seed=3, options={"hide_occluder": True})
    assert env.task.data.mocap_pos[env.task.ids.occluder_mocap][2] == HIDDEN_OCCLUDER_POS[2] and not info["target_occluded"]
    env.close()


def test_board_occlusion_matches_mujocos_ray_test():
    """`LookAtTask.board_blocks` (the line of sight from the camera to a point crosses the
    occluding board) agrees with MuJoCo's own ray-geom intersection on random lines of sight,
    blocks the line from behind the board to the hand's centre, and is False without a board."""
    task = LookAtTask(EnvConfig(occluder=True))
    rng = np.random.default_rng(0)
    blocked = agree = total = 0
    for seed in range(8):
        task.reset(np.random.default_rng(seed))
        d, g = task.data, task.ids.occluder_geom
        board = d.geom_xpos[g].copy()
        behind = task.ids.center + 2.0 * (board - task.ids.center)  # the board halfway to the hand
        assert task.board_blocks(behind, task.ids.center)
        assert not task.board_blocks(task.ids.center + 0.1, task.ids.center)  # both on the hand's side
        for _ in range(40):
            cam = board + rng.uniform(-1.0, 1.0, size=3)
            point = task.ids.center + rng.uniform(-0.1, 0.1, size=3)
            vec = point - cam
            x = mujoco.mju_rayGeom(board, d.geom_xmat[g], task.model.geom_size[g], cam, vec, int(mujoco.mjtGeom.mjGEOM_BOX))
            reference = 0.0 <= x <= 1.0
            ours = task.board_blocks(cam, point)
            total += 1
            agree += ours == reference
            blocked += ours
    # the board is 1 cm thick and ours a plane: lines grazing its rim may differ
    assert agree >= total - 3 and 40 <= blocked <= total - 40, (agree, blocked, total)
    task.close()
    plain = LookAtTask(EnvConfig())
    plain.reset(np.random.default_rng(0))
    assert plain.board_blocks(np.array([1.0, 0.0, 0.5]), plain.ids.center) is False
    plain.close()
    # every step's info says it, for the evaluation's per-step record
    env = LookAtEnv(EnvConfig(occluder=True))
    starts = []
    for seed in range(12):
        _, info = env.reset(seed=seed)
        starts.append(info["target_occluded"])
    _, _, _, _, info = env.step(np.zeros(4))
    assert isinstance(info["target_occluded"], bool) and all(isinstance(b, bool) for b in starts)
    env.close()


def test_hand_writhes_and_touches():
    task = LookAtTask(EnvConfig(target_sensors=("little_finger_touch", "wrist_flexion", "forefinger_root")))
    readings = []
    for seed in range(6):
        task.reset(np.random.default_rng(seed))
        for _ in range(60):
            task.step(np.zeros(4))
            readings.append(task.sensor_values())
    r = np.array(readings)
    assert (r[:, 0] > 0).mean() > 0.02  # the little finger sometimes touches the box
    assert r[:, 1].std() > 0.1 and r[:, 2].std() > 0.2  # joints move over much of their range
    task.close()


def test_a_coarser_physics_step_keeps_the_episode_that_the_same_controls_drive():
    """At 4 ms the hand and the camera follow the 2 ms trajectory (the wrist angles are
    position-servoed on the same Perlin targets, the camera on the same velocity commands),
    in half the mj_step calls: the premise of ``EnvConfig.physics_timestep``."""
    cfg = EnvConfig(target_sensors=("wrist_flexion", "wrist_deviation"), camera=CameraConfig(kind="conventional"))
    paths = {}
    for timestep in (None, 0.004):
        task = LookAtTask(dataclasses.replace(cfg, physics_timestep=timestep))
        assert task.model.opt.timestep == (0.002 if timestep is None else timestep)
        assert task.substeps_per_control * task.controls_per_step * task.model.opt.timestep == pytest.approx(cfg.control_dt)
        task.reset(np.random.default_rng(3))
        actions = np.random.default_rng(4).uniform(-1.0, 1.0, (60, 4))
        wrists, cams = [], []
        for a in actions:
            task.step(a)
            wrists.append(task.sensor_values())
            cams.append(task.data.cam_xpos[task.ids.camera].copy())
        paths[timestep] = np.array(wrists), np.array(cams)
        task.close()
    (w2, c2), (w4, c4) = paths[None], paths[0.004]
    assert np.ptp(w2, axis=0).min() > 0.2 and np.linalg.norm(np.diff(c2, axis=0), axis=1).sum() > 0.5  # both move
    assert np.abs(w4 - w2).max() < 0.05  # rad
    assert np.linalg.norm(c4 - c2, axis=1).max() < 0.03  # m
    # cpu-demo steps at 4 ms (measured on six fresh seeds, docs/results-cpu-demo.md); the paper's
    # preset and the paper's world keep the hand model's own step
    assert PRESETS["cpu-demo"].env.physics_timestep == 0.004
    assert PRESETS["paper"].env.physics_timestep is None and PRESETS["cpu-paper"].env.physics_timestep is None


def test_perlin_driver_interpolates_keypoints():
    rng = np.random.default_rng(0)
    drv = PerlinDriver(np.array([[-1.0, 1.0], [0.0, 2.0]]), speed=1.0, keypoint_dt=1.0, duration=5.0)
    drv.reset(rng, np.array([0.0, 1.0]))
    for k in range(5):
        assert np.allclose(drv.velocity(float(k)), drv.keypoints[k + 1])  # passes through keypoints
    # velocity is continuous across keypoints
    assert np.allclose(drv.velocity(2.0 - 1e-6), drv.velocity(2.0 + 1e-6), atol=1e-4)
    assert np.all(np.abs(drv.keypoints) <= drv.vmax)
    for _ in range(300):
        target = drv.step(0.02)
        assert np.all(target >= [-1, 0]) and np.all(target <= [1, 2])


@pytest.mark.parametrize(
    "kwargs,field",
    [
        (dict(camera=dict(fov_deg=-10.0)), "fov_deg"),
        (dict(camera=dict(resolution=0)), "resolution"),
        (dict(camera=dict(kind="fisheye")), "kind"),
        (dict(camera=dict(fovea_offset=1.5)), "fovea_offset"),
        (dict(occluder_size_range=(0.0, 3.0)), "occluder_size_range"),
        (dict(occluder_size_range=(1.0, 0.5)), "occluder_size_range"),
        (dict(sensor_noise_alpha=-0.1), "sensor_noise_alpha"),
        (dict(control_dt=0.0), "control_dt"),
        (dict(target_sensors=()), "target_sensors"),
        (dict(physics_timestep=0.003), "physics_timestep"),
        (dict(physics_timestep=0.0), "physics_timestep"),
    ],
)
def test_invalid_config_names_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        if "camera" in kwargs:
            EnvConfig(camera=CameraConfig(**kwargs["camera"]))
        else:
            EnvConfig(**kwargs)


def test_unknown_sensor_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown sensor name.*'elbow'"):
        LookAtEnv(EnvConfig(target_sensors=("wrist_flexion", "elbow")))


def test_bad_action_is_a_clear_error():
    e = LookAtEnv(EnvConfig(camera=CameraConfig(kind="conventional")))
    e.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        e.step(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        e.step(np.array([0, np.nan, 0, 0]))
    e.close()


def test_look_at_hand_yaw_keeps_the_hand_centred_and_blind_pose_sees_no_hand():
    """The Geometric baseline's yaw servo centres the hand horizontally after every step
    (whatever the agent's yaw action); the Blind baseline's pose never has the hand in view."""
    from looking.evaluation.baselines import BLIND_POSE

    env = LookAtEnv(EnvConfig(camera=CameraConfig(kind="conventional"), yaw_control="look_at_hand"))
    free = LookAtEnv(EnvConfig(camera=CameraConfig(kind="conventional")))
    offsets = []
    for seed in range(6):
        for e in (env, free):
            e.reset(seed=seed)
            for _ in range(4):
                e.step(np.array([0.5, -0.3, 0.2, 1.0], np.float32))
            t = e.task
            centre = t.data.xpos[t.ids.key_bodies].mean(axis=0)
            uv, _ = t.geometry.project(t.data.cam_xpos[t.ids.camera], t.data.cam_xmat[t.ids.camera], centre[None])
            offsets.append((e is env, abs(float(uv[0, 0, 0]))))
    servoed = [u for is_env, u in offsets if is_env]
    assert max(servoed) < 1e-3 and max(u for is_env, u in offsets if not is_env) > 0.1
    env.close()
    free.close()
    blind = LookAtEnv(EnvConfig(camera=CameraConfig(kind="foveal"), camera_pose=BLIND_POSE))
    for seed in range(4):
        _, info = blind.reset(seed=seed)
        for _ in range(5):
            _, _, _, _, info = blind.step(np.zeros(4, np.float32))
            assert not info["hand_in_view"]
    blind.close()
    with pytest.raises(ValueError, match="yaw_control"):
        EnvConfig(yaw_control="sideways")
