"""Every registered subject, and a user's MJCF, behind the one subject interface: the gymnasium
checker, the driver moving every actuator, sensors within bounds, a seed that repeats bit for
bit, the subject in view at about half the resets, a short training run from an MJCF path, and
one-line errors for a bad path or body."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from looking.cli import main
from looking.config import PAPER_TARGETS, CameraConfig, EnvConfig
from looking.env.gym import LookAtEnv
from looking.env.subjects import SUBJECTS, mjcf_subject, subject_for, with_default_targets
from looking.errors import ConfigError, MissingInput

#: A two-link arm with a position servo and a motor on its joints, a free-floating ball that
#: must be held, and no sensors, no floor, no lights: what a user might bring.
ARM_MJCF = """
<mujoco model="arm">
  <compiler angle="degree"/>
  <worldbody>
    <body name="base" pos="0 0 0.5">
      <geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.03"/>
      <joint name="shoulder" type="hinge" axis="0 1 0" range="-60 60"/>
      <body name="forearm" pos="0.2 0 0">
        <joint name="elbow" type="hinge" axis="0 1 0" range="-90 90"/>
        <geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.025"/>
        <body name="hand" pos="0.2 0 0"><geom type="sphere" size="0.04"/></body>
      </body>
    </body>
    <body name="ball" pos="0.3 0.3 0.6"><freejoint/><geom type="sphere" size="0.05"/></body>
  </worldbody>
  <actuator>
    <position name="shoulder" joint="shoulder" kp="20"/>
    <motor name="elbow" joint="elbow" ctrlrange="-1 1" gear="2"/>
  </actuator>
</mujoco>
"""


@pytest.fixture(scope="module")
def arm_mjcf(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("subject") / "arm.xml"
    path.write_text(ARM_MJCF)
    return path


def _config(name: str, arm: Path | None = None, **changes) -> EnvConfig:
    if name == "mjcf":
        cfg = EnvConfig(subject_mjcf=str(arm), subject_center_body="forearm", camera=CameraConfig(kind="foveal"), episode_seconds=2.0, **changes)
    else:
        cfg = EnvConfig(subject=name, camera=CameraConfig(kind="foveal"), episode_seconds=2.0, **changes)
    return with_default_targets(cfg)


SUBJECT_NAMES = [*SUBJECTS, "mjcf"]


@pytest.fixture(scope="module", params=SUBJECT_NAMES)
def subject_env(request, arm_mjcf):
    env = LookAtEnv(_config(request.param, arm_mjcf))
    yield request.param, env
    env.close()


def test_the_default_subject_is_the_papers_hand_with_its_five_targets():
    cfg = EnvConfig()
    assert cfg.subject == "shadow_hand" and cfg.target_sensors == PAPER_TARGETS
    assert SUBJECTS["shadow_hand"].targets == PAPER_TARGETS


def test_gymnasium_check_env_passes(subject_env):
    _, env = subject_env
    check_env(env, skip_render_check=True)


def test_the_driver_moves_every_actuator_and_the_readings_stay_in_bounds(subject_env):
    name, env = subject_env
    task = env.task
    env.reset(seed=1)
    ctrl0 = task.data.ctrl[task.ids.subject_actuators].copy()
    qpos0 = task.data.qpos[task.ids.subject_qpos].copy()
    lo, hi = task.sensors.bounds[:, 0], task.sensors.bounds[:, 1]
    for _ in range(10):
        _, _, _, _, info = env.step(np.zeros(4, np.float32))
        assert np.all(info["sensors_true"] >= lo - 1e-6) and np.all(info["sensors_true"] <= hi + 1e-6), name
    ranges = task.model.actuator_ctrlrange[task.ids.subject_actuators]
    ctrl = task.data.ctrl[task.ids.subject_actuators]
    assert np.all(ctrl != ctrl0), f"{name}: actuators the driver left still: {np.flatnonzero(ctrl == ctrl0)}"
    assert np.all(ctrl >= ranges[:, 0]) and np.all(ctrl <= ranges[:, 1])
    # The joints that a servo holds follow it (a tied joint, like Fetch's left finger, too).
    moved = np.abs(task.data.qpos[task.ids.subject_qpos] - qpos0) > 1e-4
    assert moved.mean() > 0.5, f"{name}: {moved.sum()} of {moved.size} joints moved"


def test_a_seed_repeats_bit_for_bit(subject_env):
    name, env = subject_env
    runs = []
    for _ in range(2):
        obs, info = env.reset(seed=5)
        frames, readings = [obs["image"]], [info["sensors"]]
        rng = np.random.default_rng(0)
        for _ in range(4):
            obs, _, _, _, info = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
            frames.append(obs["image"])
            readings.append(info["sensors"])
        runs.append((np.stack(frames), np.stack(readings)))
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1]), name
    obs, _ = env.reset(seed=6)
    assert not np.array_equal(obs["image"], runs[0][0][0])


def test_the_subject_is_in_view_at_about_half_the_resets(subject_env):
    """docs/subjects.md measures it at 3,000 resets (experiments/subject_in_view.py): the
    target in view at 43 to 51 % of them for every registered subject, some key body at 56 to
    74 % (the humanoid's 1.6 m of body fills more of the view sphere). 60 resets here keep the
    test short (the binomial spread at p = 0.5 is 0.065)."""
    name, env = subject_env
    infos = [env.reset(seed=s)[1] for s in range(60)]
    target = np.mean([i["target_visible"][0] for i in infos])
    body = np.mean([i["hand_in_view"] for i in infos])
    assert 0.3 <= target <= 0.7 and target <= body <= 0.9, f"{name}: target in view at {target:.2f}, some key body at {body:.2f}"


def test_the_camera_draws_the_subject_from_the_camera_bots_nearest_reset(subject_env):
    """From 0.25 m in front of the circled point (nearer than any preset's reset distance) the
    agent's widest scale draws the subject's key bodies: hiding them changes the image. A near
    clipping plane sized from a scene with a body compiled 50 m away hid everything within
    0.52 m of the camera for the gripper and the humanoid (2026-12-23)."""
    import mujoco

    from looking.env.scene import NEAR_CLIP_M

    name, env = subject_env
    task = env.task
    m, d, ids = task.model, task.data, task.ids
    assert m.vis.map.znear * m.stat.extent <= NEAR_CLIP_M + 1e-9, name
    env.reset(seed=0)
    d.qpos[ids.cambot_qpos] = (0.0, 0.5, 0.25, 0.0)
    mujoco.mj_forward(m, d)
    drawn = task.render_agent()[0].astype(int)
    key_geoms = np.flatnonzero(np.isin(m.geom_bodyid, ids.key_bodies))
    groups = m.geom_group[key_geoms].copy()
    m.geom_group[key_geoms] = 5  # a group no camera of ours draws
    try:
        hidden = task.render_agent()[0].astype(int)
    finally:
        m.geom_group[key_geoms] = groups
    changed = np.mean(np.any(drawn != hidden, axis=-1))
    assert changed >= 0.02, f"{name}: hiding its key bodies changed {changed:.1%} of the near view"


def test_other_subjects_default_to_their_own_targets_and_refuse_the_hands(arm_mjcf):
    assert with_default_targets(EnvConfig(subject="humanoid")).target_sensors == SUBJECTS["humanoid"].targets
    chosen = EnvConfig(subject="humanoid", target_sensors=("left_knee",))
    assert with_default_targets(chosen) is chosen and with_default_targets(EnvConfig()).target_sensors == PAPER_TARGETS
    cfg = _config("mjcf", arm_mjcf)
    assert cfg.target_sensors == ("joint:shoulder", "joint:elbow")  # the ball's free joint is held, not sensed
    with pytest.raises(ConfigError, match="unknown sensor name"):
        LookAtEnv(EnvConfig(subject="fetch_gripper", target_sensors=("wrist_flexion",)))


def test_a_users_mjcf_is_prepared_as_the_interface_says(arm_mjcf):
    """Free roots held, joints sensed, a servo's range from its joint (in radians though the
    file speaks degrees), the motor driven in its own range, a floor and lights of the scene's."""
    env = LookAtEnv(_config("mjcf", arm_mjcf))
    try:
        m, ids = env.task.model, env.task.ids
        assert not any(m.jnt_type[j] == 0 for j in range(m.njnt))  # no free joint left
        assert np.allclose(m.actuator_ctrlrange[ids.subject_actuators[0]], np.radians([-60, 60]))
        assert np.allclose(m.actuator_ctrlrange[ids.subject_actuators[1]], [-1, 1])
        assert list(ids.servo_qpos >= 0) == [True, False]  # the motor starts at 0, the servo at its joint
        assert m.geom("scene:floor") is not None and m.nlight == 2
        assert set(env.task.registry) >= {"joint:shoulder", "joint:elbow"}
    finally:
        env.close()


def test_a_users_mjcf_trains_end_to_end_from_the_command_line(arm_mjcf, tmp_path, capsys):
    run = tmp_path / "run"
    main(
        [
            "train", "--preset", "smoke", "--run-dir", str(run), "--no-progress", "--total-env-steps", "120",
            "--env.subject-mjcf", str(arm_mjcf), "--env.subject-center-body", "forearm",
        ]
    )  # fmt: skip
    config = json.loads((run / "config.json").read_text())
    assert config["env"]["subject_mjcf"] == str(arm_mjcf) and config["env"]["target_sensors"] == ["joint:shoulder", "joint:elbow"]
    assert any(run.glob("checkpoints/*")) or any(run.glob("*.pt"))
    capsys.readouterr()
    main(["sensors", "--env.subject-mjcf", str(arm_mjcf), "--env.subject-center-body", "forearm"])
    assert "joint:elbow" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, words",
    [
        (["sensors", "--env.subject", "octopus"], "octopus' is unknown"),
        (["sensors", "--env.subject-mjcf", "/no/such/model.xml", "--env.subject-center-body", "x"], "no such file"),
        (["sensors", "--env.subject-mjcf", "MJCF", "--env.subject-center-body", "tentacle"], "'tentacle' is not a body"),
        (["sensors", "--env.subject-mjcf", "MJCF"], "go together"),
        (["sensors", "--env.subject-mjcf", "BROKEN", "--env.subject-center-body", "x"], "MuJoCo cannot load it"),
        (["train", "--preset", "smoke", "--env.subject-mjcf", "/no/such/model.xml", "--env.subject-center-body", "x"], "no such file"),
    ],
)
def test_a_bad_subject_is_one_line_and_exit_2(argv, words, arm_mjcf, tmp_path, capsys):
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><body><geom type='sphere'/></body></worldbody>")
    argv = [str(arm_mjcf) if a == "MJCF" else str(broken) if a == "BROKEN" else a for a in argv]
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip() and not line.startswith(("WARNING", "INFO"))]
    assert exc.value.code == 2 and len(err) == 1 and words in err[0], err


def test_an_actuator_without_a_control_range_is_refused(tmp_path):
    path = tmp_path / "free_motor.xml"
    path.write_text(ARM_MJCF.replace('ctrlrange="-1 1" ', ""))
    with pytest.raises(ConfigError, match="'elbow' has no ctrlrange"):
        mjcf_subject(path, "forearm")
    with pytest.raises(MissingInput):
        mjcf_subject(tmp_path / "none.xml", "forearm")


def test_looking_subjects_lists_one_name_a_line(capsys):
    main(["subjects"])
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split()[0] for line in lines] == list(SUBJECTS)


def test_looking_view_draws_figure_one_for_every_registered_subject(tmp_path):
    for name in SUBJECTS:
        out = tmp_path / f"{name}.png"
        main(["view", "--out", str(out), "--env.subject", name])
        assert out.stat().st_size > 10_000


def test_the_warp_backend_refuses_a_subject_it_cannot_drive_in_one_line(arm_mjcf):
    pytest.importorskip("mujoco_warp")
    from looking.env.warp_backend import WarpVecEnv

    with pytest.raises(ConfigError, match="position servos on joints only.*elbow"):
        WarpVecEnv(_config("mjcf", arm_mjcf), 1, device="cpu")


def test_subject_for_caches_a_files_subject_until_it_changes(arm_mjcf, tmp_path):
    cfg = _config("mjcf", arm_mjcf)
    assert subject_for(cfg) is subject_for(dataclasses.replace(cfg))
