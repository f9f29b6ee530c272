"""The batched backends behind ``looking.make_vec_env``: the vector API, and the MuJoCo Warp
backend against the CPU environment (on warp's CPU device; the first run compiles warp's
kernels, about a minute, cached in ~/.cache/warp afterwards)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
import torch
from scipy import stats

import looking
from looking.config import CameraConfig, EnvConfig
from looking.env.task import LookAtTask

# One camera and scene for every warp test: the renderer's kernel is specialised on the
# camera set, so sharing it keeps the compile to once.
FRONTAL = dict(reset_azimuth=(-0.6, 0.6), reset_elevation=(0.3, 1.2), reset_distance=(0.3, 0.6), reset_yaw=(-0.2, 0.2))
CFG = EnvConfig(camera=CameraConfig(kind="foveal", fovea_offset=0.5), episode_seconds=0.6, occluder=True, **FRONTAL)
W = 4
# One pytest-xdist worker runs every test here, in file order (conftest.py): warp compiles its
# kernels on first use, about 100 s on a machine with a cold ~/.cache/warp, and two workers
# reaching them at once each compile them (measured: two calls of 114 and 117 s in one suite).
pytestmark = pytest.mark.xdist_group("warp")
#: Where the warp tests run: warp's CPU device here and in CI; scripts/gpu_check.sh sets cuda.
DEVICE = os.environ.get("LOOKING_TEST_WARP_DEVICE", "cpu")


def test_mujoco_backend_is_a_vector_env_with_next_step_autoreset():
    from gymnasium.vector import AutoresetMode

    cfg = EnvConfig(camera=CameraConfig(kind="conventional"), episode_seconds=0.4)
    env = looking.make_vec_env(cfg, 3, backend="mujoco")
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert env.observation_space["image"].shape == (3, 1, 21, 21, 3)
    assert env.action_space.shape == (3, 4)
    obs, info = env.reset(seed=0)
    assert obs["image"].shape == (3, 1, 21, 21, 3) and info["sensors"].shape == (3, 5)
    assert not np.array_equal(info["cambot_qpos"][0], info["cambot_qpos"][1])  # world i seeded seed + i
    truncs = [env.step(np.zeros((3, 4), np.float32))[3] for _ in range(3)]
    assert not truncs[0].any() and truncs[1].all() and not truncs[2].any()  # 2 steps, then the reset step
    env.close()


def test_the_scale_cameras_see_what_the_tiled_renderer_draws():
    """The per-scale intrinsics cameras that the ray tracer renders, drawn by C MuJoCo's
    OpenGL renderer, are the tiled renderer's scales (off-centre fovea included)."""
    task = _cpu_state(seed=3, steps=1)
    tiles = task.render_agent()
    for k, cam in enumerate(task.ids.scale_cameras):
        view = task.renderer.render_view(task.data, int(cam), CFG.camera.resolution, CFG.camera.resolution, task.agent_option)
        assert np.abs(view.astype(int) - tiles[k]).mean() < 0.5, f"scale {k}"
    task.close()


def test_bad_backend_and_device_are_refused():
    with pytest.raises(ValueError, match="backend"):
        looking.make_vec_env(CFG, 2, backend="jax")
    with pytest.raises(ValueError, match="num_worlds"):
        looking.make_vec_env(CFG, 0)
    with pytest.raises(ValueError, match="backend='warp'"):
        looking.make_vec_env(CFG, 2, backend="mujoco", device="cuda")


def test_nothing_imports_warp_unless_asked_and_missing_warp_says_how_to_install():
    code = (
        "import sys, looking, looking.cli, looking.training\n"
        "looking.make_vec_env(looking.EnvConfig(), 1)\n"
        "assert 'warp' not in sys.modules and 'mujoco_warp' not in sys.modules, 'warp imported'\n"
        "sys.modules['warp'] = None\n"
        "try:\n"
        "    looking.make_vec_env(looking.EnvConfig(), 1, backend='warp')\n"
        "except ImportError as e:\n"
        "    assert '.[warp]' in str(e), e\n"
        "else:\n"
        "    raise SystemExit('no error')\n"
        "import contextlib, io\n"
        "err = io.StringIO()\n"
        "try:\n"
        "    with contextlib.redirect_stderr(err):\n"
        "        looking.cli.main(['bench', 'env', '--backend', 'warp', '--num-worlds', '1'])\n"
        "except SystemExit as e:\n"
        "    line = err.getvalue().strip()\n"
        "    assert e.code == 2 and line.startswith('looking bench: the warp backend needs') and '.[warp]' in line, line\n"
        "else:\n"
        "    raise SystemExit('no exit')\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=240)


@pytest.fixture(scope="module")
def warp_env():
    pytest.importorskip("mujoco_warp")  # dev installs it; a user's bare install may not
    return looking.make_vec_env(CFG, W, backend="warp", device=DEVICE)


def test_gymnasium_vector_entry_point_builds_the_warp_backend(warp_env):
    """gymnasium.make_vec(..., vectorization_mode="vector_entry_point", backend="warp") is
    make_vec_env's warp backend (the same config and size as the module's env, so warp's
    compiled kernels are reused)."""
    import gymnasium

    env = gymnasium.make_vec(
        "looking/LookAt-v0", num_envs=W, vectorization_mode="vector_entry_point", config=CFG, backend="warp", device=DEVICE
    )
    try:
        assert type(env) is type(warp_env)
        obs, _ = env.reset(seed=0)
        assert isinstance(obs["image"], torch.Tensor) and tuple(obs["image"].shape) == (W, *warp_env.single_observation_space["image"].shape)
    finally:
        env.close()


def _cpu_state(seed: int, steps: int) -> LookAtTask:
    task = LookAtTask(CFG)
    rng = np.random.default_rng(seed)
    task.reset(rng)
    for _ in range(steps):
        task.step(rng.uniform(-1, 1, 4))
    return task


def test_warp_matches_cpu_for_the_same_physical_state(warp_env):
    """Same state in, same physics, sensors, images, fovea and projections out."""
    task = _cpu_state(seed=3, steps=1)
    assert task.info(task.sensor_values(), task.sensor_values())["hand_in_view"]
    warp_env.reset(seed=0)
    warp_env.load_world(2, task)

    def compare(obs_image, info):
        assert min(_correlations(task.render_agent(), obs_image[2].cpu().numpy())) >= 0.75
        cpu = task.info(task.sensor_values(), task.sensor_values())
        np.testing.assert_allclose(info["sensors_true"][2].cpu().numpy(), cpu["sensors_true"], atol=2e-3)
        np.testing.assert_allclose(info["camera_pos"][2].cpu().numpy(), cpu["camera_pos"], atol=1e-3)  # 1 mm
        np.testing.assert_allclose(info["target_uv"][2].cpu().numpy(), cpu["target_uv"], atol=5e-3, rtol=1e-3)  # the marker's projection
        assert bool(info["hand_in_view"][2]) == cpu["hand_in_view"]

    compare(warp_env.render_agent(), warp_env._info())
    action = np.array([0.5, 0.3, -0.4, -0.6])
    task.step(action)
    obs, reward, term, trunc, info = warp_env.step(torch.tensor(np.tile(action, (W, 1)), dtype=torch.float32))
    np.testing.assert_allclose(warp_env.qpos[2].cpu().numpy(), task.data.qpos, atol=1e-4)  # float32 against float64
    # every sensor of the model: joint angles tight, touch pads (contact forces) looser
    sd_cpu, sd_warp = task.data.sensordata, warp_env.sensordata[2].cpu().numpy()
    err = np.abs(sd_warp - sd_cpu)
    assert (err <= 0.05 + 0.02 * np.abs(sd_cpu)).all(), f"sensors {np.flatnonzero(err > 0.05 + 0.02 * np.abs(sd_cpu))}: {err.max():.3g}"
    compare(obs["image"], info)
    assert float(reward.abs().sum()) == 0.0 and not term.any()


def _correlations(gl: np.ndarray, img: np.ndarray) -> list[float]:
    return [float(np.corrcoef(gl[k].astype(float).ravel(), img[k].astype(float).ravel())[0, 1]) for k in range(len(gl))]


def test_warp_images_match_opengl_per_scale(warp_env):
    """Ten states with the hand in view; every scale, the off-centre fovea (offset 0.5)
    included. Measured: median correlation 0.93 / 0.95 / 0.97 / 0.99 / 0.99 from the
    widest scale in, lowest 0.83 (the floor's checker: OpenGL filters it through mipmaps,
    the ray tracer samples it; docs/scaling.md)."""
    warp_env.reset(seed=0)
    corr = []
    for seed in range(10):
        task = _cpu_state(seed, steps=1)
        warp_env.load_world(seed % W, task)
        corr.append(_correlations(task.render_agent(), warp_env.render_agent()[seed % W].cpu().numpy()))
    corr = np.array(corr)
    assert np.median(corr, axis=0).min() >= 0.9, np.round(corr, 3)
    assert corr.min() >= 0.75, np.round(corr, 3)


def test_warp_is_deterministic_under_a_seed(warp_env):
    def run():
        obs, info = warp_env.reset(seed=11)
        out = warp_env.step(torch.full((W, 4), 0.3))
        return obs["image"].clone(), info["cambot_qpos"].clone(), out[0]["image"].clone(), warp_env.qpos.clone()

    a, b = run(), run()
    for x, y in zip(a, b):
        assert torch.equal(x, y)
    assert not torch.equal(a[1][0], a[1][1])  # worlds differ from each other


def test_a_fixed_camera_sees_the_same_hand_motion_under_the_same_seed(warp_env):
    """Blind's fixed pose draws the camera pose anyway, so its worlds' hands, props and
    targets are a random-pose run's: the demo's paired tests hold across them."""
    fixed = looking.make_vec_env(CFG.replace(camera_pose=(0.0, 0.8, 1.0, 3.14)), W, backend="warp", device=DEVICE)
    _, info_a = warp_env.reset(seed=21)
    _, info_b = fixed.reset(seed=21)
    assert torch.equal(warp_env.driver.keypoints, fixed.driver.keypoints)
    assert torch.equal(warp_env.qpos[:, warp_env._subject_qpos], fixed.qpos[:, fixed._subject_qpos])
    assert torch.equal(info_a["target_index"], info_b["target_index"])
    assert not torch.allclose(info_a["cambot_qpos"], info_b["cambot_qpos"])


def test_warp_autoreset_and_bad_actions(warp_env):
    warp_env.reset(seed=1)
    truncs = [warp_env.step(torch.zeros(W, 4))[3] for _ in range(CFG.steps_per_episode + 1)]
    assert all(not t.any() for t in truncs[:-2]) and truncs[-2].all() and not truncs[-1].any()
    assert warp_env.step_count == 0  # the step after the truncation was the reset
    with pytest.raises(ValueError, match="shape"):
        warp_env.step(torch.zeros(W, 3))
    with pytest.raises(ValueError, match="finite"):
        warp_env.step(torch.full((W, 4), float("nan")))
    warp_env.overflow[1] = 4  # as mujoco_warp marks a world that ran out of contact slots
    with pytest.raises(RuntimeError, match="overflowed .* worlds \\[1\\]"):
        warp_env._check_overflow()
    warp_env.overflow.zero_()


def test_warp_reset_distributions_and_sensor_statistics_match_cpu(warp_env):
    """Two-sample KS tests: camera pose and every target sensor after a reset and one step."""
    cpu_pose, cpu_sens = [], []
    task = LookAtTask(CFG)
    rng = np.random.default_rng(0)
    for _ in range(120):
        task.reset(rng)
        task.step(np.zeros(4))
        cpu_pose.append(task.data.qpos[task.ids.cambot_qpos].copy())
        cpu_sens.append(task.sensor_values())
    warp_pose, warp_sens, targets = [], [], []
    for seed in range(12):
        warp_env.reset(seed=100 + seed)
        _, _, _, _, info = warp_env.step(torch.zeros(W, 4))
        warp_pose.append(info["cambot_qpos"].cpu().numpy())
        warp_sens.append(info["sensors_true"].cpu().numpy())
        targets.append(info["target_index"].cpu().numpy())
    warp_pose, warp_sens = np.concatenate(warp_pose), np.concatenate(warp_sens)
    cpu_pose, cpu_sens = np.array(cpu_pose), np.array(cpu_sens)
    for j in range(4):
        assert stats.ks_2samp(cpu_pose[:, j], warp_pose[:, j]).pvalue > 1e-3, f"camera joint {j}"
    for s, name in enumerate(CFG.target_sensors):
        if name == "little_finger_touch":  # mostly zeros: compare how often it touches
            assert abs((cpu_sens[:, s] > 0).mean() - (warp_sens[:, s] > 0).mean()) < 0.25
        else:
            assert stats.ks_2samp(cpu_sens[:, s], warp_sens[:, s]).pvalue > 1e-3, name
    assert set(np.concatenate(targets)) == set(range(len(CFG.target_sensors)))


# -- training on one device ------------------------------------------------------------


def test_batched_actor_acts_for_every_world_as_the_single_actor_does():
    from looking.nets.heads import Agent
    from looking.training.actor import Actor, BatchedActor

    torch.manual_seed(0)
    agent = Agent(
        in_channels=6, resolution=21, num_targets=5, num_atoms=11, torso_channels=(8, 8), policy_hidden=(16,), critic_hidden=(16,)
    )
    torch.nn.init.normal_(agent.policy.net[-1].weight, std=0.5)  # visible actions, not the near-zero initial ones
    rng = np.random.default_rng(0)
    prev = rng.integers(0, 255, (3, 1, 21, 21, 3), dtype=np.uint8)
    now = rng.integers(0, 255, (3, 1, 21, 21, 3), dtype=np.uint8)
    target = np.eye(5, dtype=np.float32)[[0, 3, 4]]
    batched = BatchedActor(agent, sigma=0.0, generator=torch.Generator().manual_seed(0))
    batched.begin_episode({"image": prev})
    actions = batched.act({"image": now, "target": target}).numpy()
    for w in range(3):
        single = Actor(agent, 5, 0.0, np.random.default_rng(0))
        single.begin_episode({"image": prev[w]})
        np.testing.assert_allclose(actions[w], single.act({"image": now[w], "target": target[w]}), atol=1e-6)
    noisy = BatchedActor(agent, sigma=0.3, generator=torch.Generator().manual_seed(0))
    noisy.begin_episode({"image": now})
    a = noisy.act({"image": now, "target": np.tile(target[:1], (3, 1))})
    assert not torch.allclose(a[0], a[1])  # noise drawn per world


def test_warp_config_is_validated():
    from looking.config import ReplayConfig
    from looking.presets import PRESETS, preset_config

    with pytest.raises(ValueError, match="actors"):
        preset_config("smoke", backend="warp", actors=2)
    with pytest.raises(ValueError, match="capacity"):
        preset_config("smoke", backend="warp", num_worlds=200, replay=ReplayConfig(capacity=1000, min_size=100))
    with pytest.raises(ValueError, match="backend"):
        preset_config("smoke", backend="jax")
    assert PRESETS["smoke"].backend == "mujoco"


def _warp_train(run, *args):
    cmd = [sys.executable, "-m", "looking.cli", "train", "--preset", "smoke", "--no-progress", "--backend", "warp", "--num-worlds", "2"]
    cmd += ["--env.episode-seconds", "0.6", "--env.target-sensors", "wrist_flexion", "wrist_deviation", "--replay.min-size", "12"]
    return [*cmd, "--checkpoint-every-s", "0", "--log-every-updates", "1", "--run-dir", str(run), *args]


def test_warp_training_run_resumes_from_its_checkpoint(tmp_path):
    """looking train --backend warp on warp's CPU device, stopped after a checkpoint, resumed,
    finished; the artifacts are a run's. (A SIGKILL mid-write is test_loop's kill -9 test: the
    checkpoint code is both backends'. Here the run stays in this process, where warp and its
    kernels are loaded already: a fresh interpreter would spend most of a minute on them.)"""
    import json

    from looking.cli import main
    from looking.training.checkpoint import latest_checkpoint
    from looking.training.logger import read_metrics

    pytest.importorskip("mujoco_warp")
    run = tmp_path / "run"
    main(_warp_train(run, "--total-env-steps", "24")[3:])
    stopped_at = int(latest_checkpoint(run).name.split("_")[1])
    assert stopped_at >= 24
    from looking.evaluation.rollouts import write_evaluation
    from looking.training import train

    train(None, run, resume=True, progress=False, total_env_steps=stopped_at + 12)
    summary = json.loads((run / "summary.json").read_text())
    assert summary["backend"] == "warp" and summary["num_worlds"] == 2 and summary["replay_device"] == "cpu"
    assert summary["env_steps"] >= stopped_at + 12 and summary["updates"] > 0
    assert (run / "curves.png").is_file() and list((run / "tb").glob("events.out.tfevents.*"))
    records = read_metrics(run)
    assert {"update", "episode"} <= {r["kind"] for r in records}
    assert (latest_checkpoint(run) / "replay.npz").is_file()
    # Evaluated on its own backend, 2 worlds per target; the agent and a still camera see the
    # same episodes (equal hand motion), so the demo's paired tests apply to warp runs.
    evals = {}
    for policy in ("agent", "zero"):
        evals[policy] = write_evaluation(run, 2, policy, 10_000)[1]
    for name, rec in evals["agent"]["per_target"].items():
        assert len(rec["end_L"]) == 2 and np.isfinite(rec["end_L"]).all() and len(rec["trajectories"][0]) == 4
        assert rec["hand_digest"] == evals["zero"]["per_target"][name]["hand_digest"], name


def test_bench_env_warp_prints_its_json(capsys):
    import json

    from looking.cli import main

    pytest.importorskip("mujoco_warp")
    main(["bench", "env", "--backend", "warp", "--num-worlds", "2", "--steps", "2", "--device", "cpu"])
    out = capsys.readouterr().out
    result = json.loads(out[out.index("{") :])
    assert result["backend"] == "warp" and result["num_worlds"] == 2 and result["renderer"] == "mujoco_warp ray tracer"
    assert result["agent_steps_per_s"] > 0 and result["physics_steps_per_s"] > 0 and 0 < result["render_share"] < 1


@pytest.mark.parametrize("subject", ["humanoid"])
def test_warp_drives_another_subject_as_the_cpu_does(subject):
    """The same physical state of another subject in both backends, then one step of zero
    action: the same joints, sensors and camera (the subject's servos, box placement and
    render groups come from the one subject interface). One subject here: each new model costs
    warp about 70 s of kernel compiling on a cold cache; fetch_gripper passed the same check on
    2026-12-23 (docs/subjects.md)."""
    pytest.importorskip("mujoco_warp")
    from looking.env.subjects import with_default_targets

    cfg = with_default_targets(EnvConfig(subject=subject, camera=CameraConfig(kind="conventional"), episode_seconds=0.6, **FRONTAL))
    task = LookAtTask(cfg)
    task.reset(np.random.default_rng(1))
    warp_env = looking.make_vec_env(cfg, 2, backend="warp", device=DEVICE)
    try:
        warp_env.reset(seed=0)
        warp_env.load_world(1, task)
        task.step(np.zeros(4))
        _, _, _, _, info = warp_env.step(torch.zeros(2, 4))
        np.testing.assert_allclose(warp_env.qpos[1].cpu().numpy(), task.data.qpos, atol=2e-3)
        cpu = task.info(task.sensor_values(), task.sensor_values())
        np.testing.assert_allclose(info["sensors_true"][1].cpu().numpy(), cpu["sensors_true"], atol=2e-3)
        np.testing.assert_allclose(info["camera_pos"][1].cpu().numpy(), cpu["camera_pos"], atol=1e-3)
    finally:
        warp_env.close()
        task.close()
