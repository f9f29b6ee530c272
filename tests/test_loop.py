"""The training run: artifacts, exact resume, kill -9, NaN handling, bad input."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from looking.cli import main
from looking.errors import RunLocked
from looking.learner import Learner, TrainingDiverged
from looking.presets import PRESETS
from looking.training import acting_source, train
from looking.training.checkpoint import latest_checkpoint, load_state
from looking.training.logger import read_metrics
from looking.training.loop import Run

SMOKE = PRESETS["smoke"]


def small(total: int = 200, **kw: object):
    return dataclasses.replace(SMOKE, total_env_steps=total, **kw)


def test_cli_train_leaves_checkpoint_logs_and_plot(tmp_path):
    run = tmp_path / "run"
    main(["train", "--preset", "smoke", "--run-dir", str(run), "--no-progress", "--total-env-steps", "240"])
    assert json.loads((run / "config.json").read_text())["preset"] == "smoke"
    assert latest_checkpoint(run) is not None
    assert list((run / "tb").glob("events.out.tfevents.*"))
    assert (run / "curves.png").stat().st_size > 10_000
    summary = json.loads((run / "summary.json").read_text())
    assert summary["env_steps"] == 240 and summary["updates"] > 0
    # the run's own rate is over its wall time; the parts' rates are over their own seconds
    assert summary["env_steps_per_wall_s"] == pytest.approx(240 / summary["wall_s"], rel=1e-3)
    assert summary["env_steps_per_s"] >= summary["env_steps_per_wall_s"]
    import mujoco

    assert summary["software"]["mujoco"] == mujoco.__version__ and summary["software"]["torch"] == torch.__version__
    from looking.machine import VECTOR_FLAGS

    assert summary["machine"]["cpus_usable"] >= 1 and set(summary["machine"]["cpu_isa"]) <= set(VECTOR_FLAGS)
    records = read_metrics(run)
    kinds = {r["kind"] for r in records}
    assert kinds == {"update", "episode"}
    episode = next(r for r in records if r["kind"] == "episode")
    assert {f"improvement/{episode['target']}", f"mean_L/{episode['target']}"} <= set(episode)
    update = next(r for r in records if r["kind"] == "update")
    for key in ("predictor_loss", "critic_loss", "policy_loss", "q_mean", "env_steps_per_s", "updates_per_s", "replay_size"):
        assert key in update
    assert any(k.startswith("predictor_L/") for k in update) and any(k.startswith("predictor_KL/") for k in update)

    # the run can be evaluated, with its policy and with a random camera
    for policy in ("agent", "random"):
        main(["evaluate", str(run), "--episodes-per-target", "1", "--policy", policy])
        result = json.loads((run / "eval" / f"{policy}.json").read_text())
        assert set(result["summary"]) == set(SMOKE.env.target_sensors)
        for rec in result["per_target"].values():
            assert len(rec["end_L"]) == 1 and len(rec["trajectories"][0]) == SMOKE.env.steps_per_episode + 1
            assert len(rec["end_uv"][0]) == SMOKE.env.camera.scales


def _params(run: Path) -> dict[str, torch.Tensor]:
    state = load_state(latest_checkpoint(run))
    return {f"{net}.{k}": v for net in ("predictor", "agent", "agent_target") for k, v in state["learner"][net].items()}


def test_resume_continues_exactly_like_an_uninterrupted_run(tmp_path):
    torch.set_num_threads(1)  # same reduction order in both runs
    train(small(total=240), tmp_path / "a", progress=False)  # stops at 240 with a checkpoint
    train(None, tmp_path / "a", resume=True, progress=False, total_env_steps=400)
    train(small(total=400), tmp_path / "b", progress=False)
    a, b = _params(tmp_path / "a"), _params(tmp_path / "b")
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key
    sa, sb = (load_state(latest_checkpoint(tmp_path / r)) for r in ("a", "b"))
    assert sa["env_steps"] == sb["env_steps"] == 400 and sa["learner"]["updates"] == sb["learner"]["updates"] > 0
    # the resumed run's curve does not double back
    steps = [r["env_steps"] for r in read_metrics(tmp_path / "a") if r["kind"] == "episode"]
    assert steps == sorted(steps) and len(steps) == len(set(steps))


def test_kill_dash_nine_then_resume(tmp_path):
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "looking.cli", "train", "--preset", "smoke", "--run-dir", str(run), "--no-progress"]
    proc = subprocess.Popen([*cmd, "--total-env-steps", "100000", "--checkpoint-every-s", "0"], stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline:
        ckpt = latest_checkpoint(run)
        if ckpt is not None and load_state(ckpt)["learner"]["updates"] > 0:
            break
        time.sleep(0.5)
    # one writer per run directory: a second trainer is refused, naming the holder
    with pytest.raises(RunLocked, match=f"pid {proc.pid} "):
        train(None, run, resume=True, progress=False)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert f"pid {proc.pid} " in (run / "lock").read_text()  # the killed writer's lock file stays, its lock does not
    ckpt = latest_checkpoint(run)
    assert ckpt is not None
    before = load_state(ckpt)
    resumed = subprocess.run(
        [
            sys.executable,
            "-m",
            "looking.cli",
            "train",
            "--resume",
            str(run),
            "--no-progress",
            "--total-env-steps",
            str(before["env_steps"] + 60),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    after = load_state(latest_checkpoint(run))
    assert after["env_steps"] == before["env_steps"] + 60
    assert after["learner"]["updates"] >= before["learner"]["updates"]
    assert not list((run / "checkpoints").glob("*.tmp"))


def test_nan_stops_the_run_and_keeps_the_last_good_checkpoint(tmp_path, monkeypatch):
    run = tmp_path / "run"
    trainer = Run(small(total=400, checkpoint_every_s=0.0), run, None, acting_source, progress=False)
    real_step = Learner.step

    def failing_step(self, batch):
        if self.updates >= 20:
            raise TrainingDiverged("critic_loss became nan at update 20")
        return real_step(self, batch)

    monkeypatch.setattr(Learner, "step", failing_step)
    with pytest.raises(TrainingDiverged, match="nan"):
        trainer.run()
    trainer.close()
    good = load_state(latest_checkpoint(run))
    assert 0 < good["learner"]["updates"] <= 20
    assert not (run / "summary.json").exists()


def test_bad_config_fails_before_writing_anything(tmp_path):
    run = tmp_path / "run"
    with pytest.raises(SystemExit) as exc:
        main(["train", "--run-dir", str(run), "--replay.batch-size", "0"])
    assert exc.value.code != 0 and not run.exists()
    with pytest.raises(SystemExit):
        main(["train", "--preset", "nonsense", "--run-dir", str(run)])
    with pytest.raises(SystemExit) as exc:
        main(["train", "--resume", str(tmp_path / "missing")])
    assert exc.value.code == 2 and not (tmp_path / "missing").exists()
    train(small(total=40), run, progress=False)
    with pytest.raises(FileExistsError, match="--resume"):
        train(small(total=40), run, progress=False)
