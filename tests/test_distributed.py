"""Distributed training on Ray: a 2-actor run, the cross-process limiter, resume, a killed
actor, Ctrl-C, and that no Ray process outlives a run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from looking.presets import PRESETS
from looking.replay import Episode
from looking.training.checkpoint import latest_checkpoint, load_state
from looking.training.distributed import ReplayService
from looking.training.logger import read_metrics

# Every test that starts Ray runs on one pytest-xdist worker, one at a time: they count the
# machine's Ray processes before and after (conftest.py).
pytestmark = pytest.mark.xdist_group("ray")

pytest.importorskip("ray")

SMOKE = PRESETS["smoke"]
R = SMOKE.replay
TOL = R.spi_tolerance * R.batch_size


def _ray_pids() -> set[int]:
    """Pids of Ray's daemons and workers on this machine."""
    out = subprocess.run(["pgrep", "-f", "raylet|gcs_server|ray::|default_worker.py"], capture_output=True, text=True)
    return {int(p) for p in out.stdout.split()}


def _train(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "looking.cli", "train", "--no-progress", "--actors", "2", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def _start(run, total: int, resume: bool = False) -> subprocess.Popen:
    """The driver in a session of its own, as a shell's foreground job would be (``resume``:
    continuing the run in ``run``)."""
    cmd = [sys.executable, "-m", "looking.cli", "train", "--no-progress", "--actors", "2", "--resume" if resume else "--run-dir", str(run)]
    return subprocess.Popen(
        [*cmd, "--total-env-steps", str(total)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )


def _assert_no_ray_left(before: set[int]) -> None:
    for _ in range(50):  # daemons take a moment to exit after ray.shutdown()
        left = _ray_pids() - before
        if not left:
            return
        time.sleep(0.2)
    raise AssertionError(f"Ray processes left behind: {sorted(left)}")


def _acting_actor_pid(run, proc: subprocess.Popen, timeout: float, skip: int = 0) -> int:
    """Pid of the run's actor 0 once it has been acting a few seconds (mid-run); ``skip``:
    the actor records of the run before this process started (a resumed run)."""
    victim = None
    deadline = time.monotonic() + timeout
    while victim is None and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.5)
        records = [r for r in read_metrics(run) if r["kind"] == "actor"][skip:] if run.exists() else []
        actors = [r for r in records if r["index"] == 0]
        victim = actors[0]["pid"] if actors else None
    assert victim is not None, "no actor started"
    time.sleep(3.0)  # mid-run: it is acting now
    return victim


def _limiter_gap(rec: dict) -> float:
    """spi * (inserted - min_size) - sampled: the learner's remaining sample budget."""
    return R.samples_per_insert * (rec["replay_inserted"] - R.min_size) - rec["replay_sampled"]


def test_two_actor_run_limits_its_ratio_resumes_survives_a_killed_actor_and_ctrl_c(tmp_path):
    """One run, then its resumption: the limiter across processes and the in-process run's
    artifacts; in the resumed part an actor killed mid-run and restarted, then Ctrl-C; no Ray
    process outlives either. (One test, two Ray runs: each run costs half a minute of
    starting and stopping, so these are not three tests of their own.)"""
    before = _ray_pids()
    run = tmp_path / "run"
    first = _train("--run-dir", str(run), "--total-env-steps", "300", "--eval-every-s", "5")
    assert first.returncode == 0, first.stderr[-3000:]
    _assert_no_ray_left(before)

    summary = json.loads((run / "summary.json").read_text())
    assert summary["actors"] == 2 and summary["actor_restarts"] == 0
    assert summary["env_steps"] >= 300 and summary["updates"] > 0
    # A bound for pathologies (a Ray call per step would cost about half the acting time), not
    # the speed goal: that is looking bench actors' (< 5 %, measured 0.8 %, docs/scaling.md), since
    # timed tests on this shared machine drift: this run measured 1.5-2.5 % alone and 5.4-5.8 %
    # late in a full suite on a slow afternoon, which failed CI at the old 5 % bound.
    assert summary["ray_overhead_fraction"] < 0.25
    # Same artifacts as the in-process run.
    assert latest_checkpoint(run) is not None and (run / "curves.png").is_file()
    assert list((run / "tb").glob("events.out.tfevents.*"))
    records = read_metrics(run)
    assert {"update", "episode", "actor"} <= {r["kind"] for r in records}
    updates = [r for r in records if r["kind"] == "update"]
    assert all("policy_lag" in r and r["policy_lag"] >= 0 for r in updates)

    # The limiter held across processes: at every log the budget stayed within what
    # two actors can overshoot by (one episode each) and the learner's tolerance; after
    # the final drain it is within one batch.
    episode_steps = SMOKE.env.steps_per_episode
    for rec in updates:
        assert -TOL - 1e-6 <= _limiter_gap(rec) <= TOL + R.batch_size + 2 * episode_steps * R.samples_per_insert, rec
    final = {"replay_inserted": summary["replay_inserted"], "replay_sampled": summary["replay_sampled"]}
    assert -TOL <= _limiter_gap(final) < R.batch_size - TOL
    ratio = summary["replay_sampled"] / (summary["replay_inserted"] - R.min_size)
    assert abs(ratio - R.samples_per_insert) / R.samples_per_insert < 0.1

    # Resume the distributed run with a larger budget.
    state = load_state(latest_checkpoint(run))
    predictor_steps = {int(v["step"]) for v in state["learner"]["predictor_opt"]["state"].values()}
    assert predictor_steps == {state["learner"]["updates"]}  # one predictor step per learner update
    # Resume the distributed run; kill its actor 0 once it acts; once the restarted actor acts
    # too, Ctrl-C, which in a terminal signals the whole process group: the driver and the Ray
    # daemons it started (gcs_server, raylet) alike. The run checkpoints and stops cleanly.
    first_actors = len([r for r in read_metrics(run) if r["kind"] == "actor"])
    proc = _start(run, 100_000, resume=True)
    try:
        victim = _acting_actor_pid(run, proc, timeout=120, skip=first_actors)
        os.kill(victim, signal.SIGKILL)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None and not _restarted(run, first_actors):
            time.sleep(0.5)
        assert proc.poll() is None and _restarted(run, first_actors), "the killed actor was not restarted"
        time.sleep(2.0)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 0, err[-3000:]
    _assert_no_ray_left(before)
    after = json.loads((run / "summary.json").read_text())
    assert after["stopped_early"] and after["env_steps"] < 100_000 and after["actor_restarts"] >= 1
    assert after["updates"] > state["learner"]["updates"]
    assert load_state(latest_checkpoint(run))["learner"]["updates"] > state["learner"]["updates"]  # the stop's checkpoint
    restarted = _restarted(run, first_actors)
    assert restarted[0]["pid"] != victim
    steps = [r["env_steps"] for r in read_metrics(run) if r["kind"] == "update"]
    assert steps == sorted(steps), "curves double back after the resume"


def _restarted(run, skip: int) -> list[dict]:
    """Actor 0's records of a later incarnation, after the first ``skip`` actor records."""
    records = [r for r in read_metrics(run) if r["kind"] == "actor"][skip:]
    return [r for r in records if r["index"] == 0 and r["incarnation"] >= 1]


def test_ctrl_c_stops_a_parallel_sweep_and_its_runs_checkpoint(tmp_path):
    """Ctrl-C during `looking experiment --parallel-jobs 2`: each running job (a Ray task)
    saves a checkpoint and stops, the command exits, and no Ray process is left."""
    before = _ray_pids()
    out = tmp_path / "occluder"
    cmd = [sys.executable, "-m", "looking.cli", "experiment", "occluder", "--seeds", "2", "--parallel-jobs", "2", "--out", str(out)]
    cmd += ["--preset", "smoke", "--total-env-steps", "100000", "--episodes-per-target", "1", "--no-report", "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    runs = [out / "occluder-s0", out / "occluder-s1"]
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and not all((r / "metrics.jsonl").exists() and read_metrics(r) for r in runs):
            time.sleep(0.5)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=180)
    finally:
        proc.kill()
    assert proc.returncode != 0 and "KeyboardInterrupt" in err, err[-3000:]
    for run in runs:
        summary = json.loads((run / "summary.json").read_text())
        assert summary["stopped_early"] and summary["env_steps"] < 100000, summary
        assert latest_checkpoint(run) is not None
    status = json.loads((out / "experiment.json").read_text())
    assert set(status["jobs"].values()) == {"pending"}
    _assert_no_ray_left(before)


def test_parallel_sweep_that_cannot_fit_is_refused_before_any_job_starts(tmp_path):
    """Jobs whose actors would wait for CPUs the jobs themselves hold would hang: refused."""
    from looking.experiment import run_experiment

    before = _ray_pids()
    actors = os.cpu_count() or 1  # 2 jobs x (1 + actors) CPUs > the machine's CPUs
    with pytest.raises(ValueError, match=rf"need {2 * (1 + actors)} CPUs; the Ray cluster has \d+: lower"):
        run_experiment("occluder", tmp_path / "occ", "smoke", seeds=2, actors=actors, progress=False, report=False, parallel_jobs=2)
    assert not list((tmp_path / "occ").glob("occluder-s*"))
    _assert_no_ray_left(before)


def _episode(steps: int, shape: tuple[int, ...] = (1, 4, 4, 3)) -> Episode:
    return Episode(
        frames=np.zeros((steps + 1, *shape), np.uint8),
        sensors=np.zeros((steps + 1, 5), np.float32),
        actions=np.zeros((steps, 4), np.float32),
        target=0,
    )


def test_replay_service_refuses_both_sides_at_the_limiter_bounds():
    service = ReplayService(1000, (1, 4, 4, 3), 5, 1, 0, samples_per_insert=2.0, min_size=40, batch_size=10, tolerance_batches=1.0)
    assert service.sample(10)[0] is None  # below min_size
    while service.can_insert():
        service.insert([_episode(20)])
    c = service.counters()
    assert 2.0 * (c["inserted"] - 40) - c["sampled"] > 10  # actors stopped: learner is behind
    while (batch := service.sample(10)[0]) is not None:
        assert batch.frames.shape[0] == 10
    c = service.counters()
    gap = 2.0 * (c["inserted"] - 40) - c["sampled"]
    assert -10 <= gap < 0 + 1e-9 and service.can_insert()  # learner stopped: actors may go on
    off = ReplayService(1000, (1, 4, 4, 3), 5, 1, 0, 2.0, 40, 10, 1.0, limited=False)
    for _ in range(10):
        off.insert([_episode(20)])
    assert off.can_insert()
