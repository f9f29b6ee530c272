"""Every edge a user meets: one-line errors with exit 2 and nothing written, checkpoints that
hold data only, damaged checkpoints survived, one writer per run directory, a full disk, and
gymnasium's vector entry point."""

from __future__ import annotations

import dataclasses
import errno
import json
import shutil
from pathlib import Path

import gymnasium
import numpy as np
import pytest
import torch

import looking
from looking.cli import main
from looking.errors import CheckpointError, DiskFull, RunDirError, RunLocked
from looking.presets import PRESETS
from looking.training import train
from looking.training.checkpoint import RunLock, checkpoints, latest_checkpoint, load_state

SMOKE = PRESETS["smoke"]


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """A finished smoke run with two checkpoints (replay included)."""
    run = tmp_path_factory.mktemp("edges") / "run"
    train(dataclasses.replace(SMOKE, total_env_steps=80, checkpoint_every_s=0.0), run, progress=False)
    assert len(checkpoints(run)) == 2
    return run


def _tree(root: Path) -> dict[str, tuple[int, int]]:
    """Every file under root with its size and mtime, but the run lock (it names the last
    process that took it, which is not output)."""
    return {
        str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != "lock"
    }


def _truncate(path: Path, keep: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def _damaged(kind: str, trained: Path, tmp: Path) -> Path:
    """A run directory (or path) damaged in the way ``kind`` names."""
    if kind == "missing":
        return tmp / "no-such-dir"
    if kind == "not-a-run":
        (tmp / "empty").mkdir()
        return tmp / "empty"
    if kind == "a-file":
        (tmp / "file.txt").write_text("hello")
        return tmp / "file.txt"
    run = tmp / "run"
    shutil.copytree(trained, run)
    if kind == "no-checkpoint":
        shutil.rmtree(run / "checkpoints")
    elif kind == "corrupt-config":
        (run / "config.json").write_text('{"env": {"camera": ')
    elif kind == "invalid-config":
        data = json.loads((run / "config.json").read_text())
        data["replay"]["batch_size"] = -3
        (run / "config.json").write_text(json.dumps(data))
    elif kind == "truncated-checkpoints":
        for ckpt in checkpoints(run):
            _truncate(ckpt / "state.pt")
    else:
        raise AssertionError(kind)
    return run


RUN_COMMANDS = {
    "evaluate": lambda run, tmp: ["evaluate", str(run), "--episodes-per-target", "1"],
    "video": lambda run, tmp: ["video", str(run), "--out", str(tmp / "out" / "ep.gif")],
    "report": lambda run, tmp: ["report", str(run), "--out", str(tmp / "out"), "--no-video"],
    "train-resume": lambda run, tmp: ["train", "--resume", str(run), "--no-progress"],
    "time-to-effect": lambda run, tmp: ["time-to-effect", str(run), "--episodes-per-target", "2", "--no-progress"],
}
BAD_RUNS = ("missing", "not-a-run", "a-file", "no-checkpoint", "corrupt-config", "invalid-config", "truncated-checkpoints")


def _one_line_exit_2(capsys, argv: list[str]) -> str:
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip() and not line.startswith(("WARNING", "INFO"))]
    assert exc.value.code == 2, (argv, err)
    assert len(lines) == 1 and lines[0].startswith("looking"), (argv, err)
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize("kind", BAD_RUNS)
@pytest.mark.parametrize("command", sorted(RUN_COMMANDS))
def test_every_run_command_fails_on_a_bad_run_with_one_line_and_writes_nothing(command, kind, trained, tmp_path, capsys):
    if command == "report" and kind in ("no-checkpoint", "truncated-checkpoints"):
        pytest.skip("report reads evaluation results, not checkpoints")
    target = _damaged(kind, trained, tmp_path)
    before = _tree(tmp_path)
    line = _one_line_exit_2(capsys, RUN_COMMANDS[command](target, tmp_path))
    assert str(target.name) in line or "eval/agent.json" in line, line
    assert _tree(tmp_path) == before, "a failed command wrote or changed files"


@pytest.mark.parametrize(
    "argv",
    [
        ["train", "--env.target-sensors", "no_such_joint"],
        ["train", "--preset", "nope"],
        ["train", "--replay.batch-size", "-3"],
        ["baseline", "blind", "--preset", "nope"],
        ["experiment", "demo", "--preset", "nope"],
        ["evaluate", "RUN", "--episodes-per-target", "many"],
        ["view", "--env.camera.resolution", "0"],
        ["sensors", "--env.camera.kind", "nose"],
        ["time-to-effect", "RUN", "--alpha", "x"],
        ["time-to-effect", "RUN", "--episodes-per-target", "1"],
        ["evaluate", "RUN", "--episodes-per-target", "0"],
        ["calibrate", "--episodes", "0"],
        ["view", "--out", "/proc/no/such/x.png"],
    ],
)
def test_bad_values_fail_with_one_line_and_write_nothing(argv, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = [str(tmp_path / "run") if a == "RUN" else a for a in argv]
    if argv[0] in ("train", "baseline", "experiment"):
        argv += ["--run-dir", str(tmp_path / "new")] if argv[0] == "train" else ["--out", str(tmp_path / "new")]
    line = _one_line_exit_2(capsys, argv)
    assert any(word in line for word in ("nope", "no_such_joint", "-3", "many", "0", "nose", "x", "1", "No such file")), line
    assert list(tmp_path.iterdir()) == [], "a failed command wrote files"


def test_debug_shows_the_traceback(tmp_path, monkeypatch):
    with pytest.raises(RunDirError):
        main(["evaluate", str(tmp_path / "missing"), "--debug"])
    monkeypatch.setenv("LOOKING_DEBUG", "1")
    with pytest.raises(RunDirError):
        main(["evaluate", str(tmp_path / "missing")])


def test_a_checkpoint_that_pickles_code_is_refused_and_nothing_runs(trained, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    marker = tmp_path / "pwned"

    class Payload:
        def __reduce__(self):
            return (Path.touch, (marker,))

    for ckpt in checkpoints(run):
        state = load_state(ckpt)
        state["config"] = Payload()
        torch.save(state, ckpt / "state.pt")
    with pytest.raises(CheckpointError, match="holds more than data"):
        load_state(latest_checkpoint(run))
    line = _one_line_exit_2(capsys, ["evaluate", str(run), "--episodes-per-target", "1"])
    assert "holds more than data" in line or "can be read" in line
    assert not marker.exists(), "loading a checkpoint ran code"


@pytest.mark.parametrize("damage", ["state.pt", "replay.npz"])
def test_resume_skips_a_truncated_newest_checkpoint(damage, trained, tmp_path, caplog):
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    newest, previous = checkpoints(run)
    _truncate(newest / damage)
    summary = train(None, run, resume=True, progress=False, total_env_steps=120)
    assert summary["env_steps"] == 120
    assert any("skipping checkpoint" in r.message and newest.name in r.message for r in caplog.records)
    assert load_state(latest_checkpoint(run))["env_steps"] == 120


def test_evaluation_uses_the_previous_checkpoint_when_the_newest_is_damaged(trained, tmp_path, caplog):
    from looking.evaluation.rollouts import evaluate_run

    run = tmp_path / "run"
    shutil.copytree(trained, run)
    newest, previous = checkpoints(run)
    _truncate(newest / "state.pt")
    result = evaluate_run(str(run), episodes_per_target=1)
    assert result["checkpoint"] == previous.name
    assert any("skipping checkpoint" in r.message for r in caplog.records)


def test_evaluate_shows_a_progress_bar_that_changes_nothing(trained, tmp_path, capsys):
    """`looking evaluate` runs minutes on a preset: it shows a bar over its episodes on stderr
    (--no-progress hides it), and the evaluation is the same with and without it."""
    runs = {}
    for flag in ([], ["--no-progress"]):
        out = tmp_path / f"eval{len(flag)}.json"
        capsys.readouterr()
        main(["evaluate", str(trained), "--episodes-per-target", "1", "--out", str(out), *flag])
        err = capsys.readouterr().err
        assert ("evaluate" in err and "episode" in err) == (not flag), err
        runs[bool(flag)] = json.loads(out.read_text())["per_target"]
    assert runs[True] == runs[False]


def test_one_writer_per_run_directory_and_a_lost_holder_does_not_block(tmp_path):
    run = tmp_path / "run"
    with RunLock(run):
        (run / "config.json").write_text("{}")
        with pytest.raises(RunLocked, match="pid "):
            with RunLock(run):
                pass
    # A lock file left by a machine that was lost (no process holds its lock): not a block.
    (run / "lock").write_text("pid 999999 on a-lost-host\n")
    with RunLock(run):
        assert "a-lost-host" not in (run / "lock").read_text()
    # A lock that made the directory and saw nothing written leaves nothing behind.
    with RunLock(tmp_path / "fresh"):
        pass
    assert not (tmp_path / "fresh").exists()


def test_a_full_disk_while_checkpointing_keeps_the_previous_checkpoint(tmp_path, capsys, monkeypatch):
    run = tmp_path / "run"
    train(dataclasses.replace(SMOKE, total_env_steps=40), run, progress=False)
    before = latest_checkpoint(run)
    latest_text = (run / "checkpoints" / "latest").read_text()

    def full(self, path):
        with open(path, "wb") as f:
            f.write(b"\0" * 1000)  # a partial file, then the device is full
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr("looking.replay.Replay.save", full)
    line = _one_line_exit_2(capsys, ["train", "--resume", str(run), "--no-progress", "--total-env-steps", "80"])
    assert "no space left" in line and before.name in line
    assert latest_checkpoint(run) == before and (run / "checkpoints" / "latest").read_text() == latest_text
    assert not list((run / "checkpoints").glob("*.tmp"))
    assert load_state(before)["env_steps"] == 40
    with pytest.raises(DiskFull):
        train(None, run, resume=True, progress=False, total_env_steps=80)


def test_gymnasium_vector_entry_point():
    env = gymnasium.make_vec(
        "looking/LookAt-v0", num_envs=2, vectorization_mode="vector_entry_point", camera="conventional", backend="mujoco"
    )
    try:
        obs, _ = env.reset(seed=0)
        assert env.num_envs == 2 and obs["image"].shape == (2, 1, 21, 21, 3)
        obs, *_ = env.step(np.zeros((2, 4), dtype=np.float32))
        assert obs["target"].shape == (2, 5)
    finally:
        env.close()
    assert gymnasium.spec("looking/LookAt-v0").vector_entry_point == "looking.env.vector:make_vec_entry_point"
    assert looking.make_vec_env  # the function the entry point builds on


def test_hiding_the_board_of_a_run_without_one_is_a_clear_error_that_writes_nothing(trained, tmp_path, capsys):
    out = tmp_path / "hidden.json"
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", str(trained), "--episodes-per-target", "1", "--out", str(out), "--hide-occluder", "--no-progress"])
    assert exc.value.code == 2 and "no occluding board" in capsys.readouterr().err
    assert not out.exists()


def test_evaluate_a_subset_of_targets(trained, tmp_path, capsys):
    """--targets evaluates only those sensors, written beside the full evaluation under its own
    name; an unknown sensor is a clear error that writes nothing."""
    from looking.training.checkpoint import load_run_config

    first = load_run_config(trained).env.target_sensors[0]
    main(["evaluate", str(trained), "--episodes-per-target", "1", "--targets", first, "--no-progress"])
    written = json.loads((trained / "eval" / f"agent-{first}.json").read_text())
    assert list(written["per_target"]) == [first]
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", str(trained), "--targets", "no_such_sensor", "--out", str(tmp_path / "x.json"), "--no-progress"])
    assert exc.value.code == 2 and "no_such_sensor" in capsys.readouterr().err and not (tmp_path / "x.json").exists()


def test_an_unexpected_exception_is_reported_as_a_bug_with_its_traceback(monkeypatch, capsys):
    """A ValueError (or any exception) raised deep in the code is not a user's mistake: the
    command prints its traceback and one line saying it is a bug and what to report (exit 1).
    A UserError raised the same way is one line (exit 2)."""
    import looking.env.sensors as sensors_module
    from looking.errors import ConfigError

    def broken(model, subject=None):
        raise ValueError("an internal shape did not match")

    monkeypatch.setattr(sensors_module, "build_registry", broken)
    with pytest.raises(SystemExit) as exc:
        main(["sensors"])
    err = capsys.readouterr().err
    assert exc.value.code == 1 and "Traceback" in err and "an internal shape did not match" in err
    assert "this is a bug in looking" in err.splitlines()[-1] and "config.json" in err.splitlines()[-1]

    def refused(model, subject=None):
        raise ConfigError("EnvConfig.x=3 is out of range")

    monkeypatch.setattr(sensors_module, "build_registry", refused)
    line = _one_line_exit_2(capsys, ["sensors"])
    assert "EnvConfig.x=3 is out of range" in line


@pytest.mark.parametrize("gpu", [False, True])
def test_the_software_renderer_is_a_warning_only_beside_a_gpu(monkeypatch, caplog, gpu):
    import looking.env.camera as camera
    from looking.config import EnvConfig
    from looking.env.gym import LookAtEnv

    monkeypatch.setattr(camera, "gpu_present", lambda: gpu)
    monkeypatch.setattr(camera.SceneRenderer, "_logged_renderer", False)
    with caplog.at_level("INFO", logger="looking.env.camera"):
        env = LookAtEnv(EnvConfig())
        env.reset(seed=0)
        env.close()
    (record,) = [r for r in caplog.records if "GL_RENDERER" in r.getMessage()]
    software = "llvmpipe" in record.getMessage().lower() or "softpipe" in record.getMessage().lower()
    assert record.levelname == ("WARNING" if gpu and software else "INFO")
