"""Every evaluation command end to end on tiny smoke-sized runs: baseline, experiment (with
an interrupted sweep continuing), report with every figure, video."""

from __future__ import annotations

import json
import os

import imageio.v2 as imageio
import pytest

import looking.evaluation.baselines as baselines
import looking.experiment as experiment_module
from looking.cli import main
from looking.experiment import plan, run_experiment

TINY = ["--preset", "smoke", "--total-env-steps", "120", "--episodes-per-target", "1", "--no-progress"]
OVERRIDES = {"total_env_steps": 120}


def test_plan_lists_every_run_the_table_and_figures_need():
    from looking.presets import PRESETS

    base = PRESETS["smoke"]
    jobs = plan("table1", base, seeds=2)
    names = [j.name for j in jobs]
    assert len(names) == 2 * 2 * 4 and "still-conventional-s0" in names and "ours-foveal-s1" in names
    # Blind and the Oracle's poses are one job that watches one hand, writing both rows' directories;
    # it needs Ours (its end views are Oracle poses), listed before it, and starts only once Ours is done
    still = next(j for j in jobs if j.name == "still-foveal-s1")
    assert still.method == "still" and still.still_directories == ("blind-foveal-s1", "oracle-foveal-s1")
    assert still.needs == ("ours-foveal-s1",) and names.index("ours-foveal-s1") < names.index("still-foveal-s1")
    from looking.experiment import next_ready

    pending = [still, next(j for j in jobs if j.name == "random-foveal-s1")]
    assert next_ready(pending, set()).name == "random-foveal-s1"
    assert next_ready(pending[:1], set()) is None and next_ready(pending[:1], {"ours-foveal-s1"}) is still
    noise = plan("noise", base, seeds=1, alphas=(0.0, 0.4))
    assert [j.base.env.sensor_noise_alpha for j in noise] == [0.0, 0.4]
    assert all(j.base.env.camera.kind == "conventional" and j.base.env.camera.resolution == 47 for j in noise)
    assert [j.base.env.camera.fovea_offset for j in plan("fovea", base, seeds=1)] == [-0.5, 0.0, 0.5]
    assert plan("occluder", base, seeds=1)[0].base.env.occluder
    with pytest.raises(ValueError, match="unknown"):
        plan("nonsense", base, seeds=1)
    with pytest.raises(ValueError, match="seeds"):
        plan("table1", base, seeds=0)
    later = plan("demo", base, seeds=2, first_seed=2)  # report seeds after the tuning seeds 0 and 1
    assert [j.name for j in later] == ["ours-s2", "random-s2", "blind-s2", "ours-s3", "random-s3", "blind-s3"]
    assert [j.seed for j in later] == [2, 2, 2, 3, 3, 3]
    with pytest.raises(ValueError, match="first_seed"):
        plan("demo", base, seeds=1, first_seed=-1)


@pytest.mark.timeout(900)
def test_commands_end_to_end(tmp_path, monkeypatch, capsys):
    exp = tmp_path / "table1"
    # An interrupted sweep: the third job fails; the rerun continues without redoing the first two.
    real = experiment_module.run_baseline
    calls: list[str] = []

    def flaky(method, base, camera, seed, out, *args, **kwargs):
        calls.append(out.name)
        if len(calls) == 3:
            raise KeyboardInterrupt("simulated Ctrl-C")
        return real(method, base, camera, seed, out, *args, **kwargs)

    monkeypatch.setattr(baselines, "ORACLE_POSES", baselines.ORACLE_POSES[:2])  # a shorter sweep for CI
    monkeypatch.setattr(experiment_module, "run_baseline", flaky)
    with pytest.raises(KeyboardInterrupt):
        run_experiment(
            "table1", exp, "smoke", 1, episodes_per_target=1, progress=False, report=False, overrides=OVERRIDES, cameras=("foveal",)
        )
    done = {p.parent.parent.name: p.stat().st_mtime_ns for p in exp.glob("*/eval/agent.json")}
    assert set(done) == {"random-foveal-s0", "geometric-foveal-s0"}  # Ours failed; the still job waits for it
    monkeypatch.setattr(experiment_module, "run_baseline", real)
    agent_targets = ["wrist_flexion", "thumb_root"]  # the targets whose Ours end view is an Oracle pose
    with pytest.raises(ValueError, match="not the preset's targets"):  # a typo is refused before any job starts
        run_experiment("table1", exp, "smoke", 1, progress=False, overrides=OVERRIDES, judge_targets=("wrist_flex",))
    main(["experiment", "table1", "--out", str(exp), "--cameras", "foveal", "--no-report", "--targets", *agent_targets, *TINY])
    results = {p.parent.parent.name: p for p in exp.glob("*/eval/agent.json")}
    assert set(results) == {f"{m}-foveal-s0" for m in ("blind", "random", "geometric", "ours", "oracle")}
    assert all(results[k].stat().st_mtime_ns == t for k, t in done.items()), "finished jobs were run again"
    assert not (exp / "oracle-foveal-s0" / "partial").exists()  # the still rows' collection is removed once written
    oracle = json.loads(results["oracle-foveal-s0"].read_text())
    assert len(oracle["poses"]) == 2 and set(oracle["best_pose"]) == set(oracle["per_target"])
    # Ours' typical end view of every target is a still pose of the Oracle's, on the same episodes
    ours = json.loads(results["ours-foveal-s0"].read_text())
    assert set(oracle["agent_views"]) == set(agent_targets) and set(agent_targets) < set(ours["per_target"])
    for target, view in oracle["agent_views"].items():
        assert view["pose"] == pytest.approx(baselines.agent_end_poses(ours)[target], abs=1e-4)
        assert view["hand_digest"] == ours["per_target"][target]["hand_digest"] == view["sweep_best"]["hand_digest"]
    best = {t: b["pose_index"] for t, b in oracle["best_pose"].items()}
    assert all(k in (0, 1) or k.startswith("agent-") for k in best.values())
    status = json.loads((exp / "experiment.json").read_text())["jobs"]
    assert status["still-foveal-s0"] == "done"
    for name, path in results.items():
        data = json.loads(path.read_text())
        assert data["method"] == name.split("-")[0] and data["camera"] == "foveal"
        assert all(len(rec["end_L"]) == 1 for rec in data["per_target"].values())

    # One baseline on its own, the other camera.
    blind_c = tmp_path / "blind-c"
    main(["baseline", "blind", "--camera", "conventional", "--out", str(blind_c), *TINY])
    assert json.loads((blind_c / "eval" / "agent.json").read_text())["config"]["env"]["camera"]["kind"] == "conventional"

    # The figure experiments (each with one run: the table's Ours run is their alpha 0 and
    # offset 0), then a report over everything.
    for name, extra in (("noise", ["--alphas", "0.4"]), ("fovea", ["--offsets", "0.5"])):
        main(["experiment", name, "--out", str(tmp_path / name), "--no-report", *extra, *TINY])
    # The occluder sweep in process (its parallel form, as Ray tasks, is the next test's).
    occ = tmp_path / "occluder"
    main(["experiment", "occluder", "--out", str(occ), "--no-report", *TINY])
    assert json.loads((occ / "experiment.json").read_text())["jobs"] == {"occluder-s0": "done"}
    report = tmp_path / "report"
    main(
        [
            "report",
            str(exp),
            str(blind_c),
            str(tmp_path / "noise"),
            str(tmp_path / "fovea"),
            str(tmp_path / "occluder"),
            "--out",
            str(report),
        ]
    )
    table = (report / "table1.md").read_text()
    for row in ("Blind (c)", "Blind (f)", "Random (f)", "Geometric (f)", "Ours (f)", "Oracle (f)"):
        assert f"| {row} [" in table
    assert "| Ours (c) [" not in table  # the only conventional Ours run has sensor noise: figure 5, not Table 1
    # one evaluation episode per target admits no paired test between rows (test_report tests them)
    assert "Paired steps between neighbouring rows:\n\n(none: no two neighbouring rows share" in table
    assert json.loads((report / "table1_steps.json").read_text()) == []
    for fig in (
        "fig1_view",
        "fig4a_improvement",
        "fig4b_mean_L",
        "fig5_noise",
        "fig6a_first_last",
        "fig6bc_behavioral_fovea",
        "fig7_fovea_offset",
        "fig8_camera_positions",
        "fig9_occluder",
    ):
        assert (report / f"{fig}.png").stat().st_size > 5_000, fig
    text = (report / "report.md").read_text()
    assert "Not drawn" not in text
    assert "the fovea pulls the framing" in text and "| mean end u at +0 | at +0.5 |" in text  # figure 7 claim, tested
    assert (report / "table1.csv").read_text().count("\n") > 10
    video = next(report.glob("episode_*.mp4"))
    assert len(imageio.mimread(video, memtest=False)) == 21  # f_0 .. f_20 of a 4 s episode

    # A figure sweep reported alone (looking experiment fovea with offsets -0.5 and 0.5, say)
    # has no result under Table 1's conditions: its figures, and the table said absent.
    alone = tmp_path / "figures-alone"
    main(["report", str(tmp_path / "fovea"), str(tmp_path / "noise"), "--out", str(alone), "--no-video"])
    text = (alone / "report.md").read_text()
    assert not (alone / "table1.md").exists() and "- table1: no result under Table 1's conditions" in text
    assert (alone / "fig8_camera_positions.png").exists() is False and (alone / "fig1_view.png").stat().st_size > 5_000

    # A GIF of one episode of a trained run.
    gif = tmp_path / "ep.gif"
    main(["video", str(exp / "ours-foveal-s0"), "--target", "wrist_flexion", "--out", str(gif)])
    assert len(imageio.mimread(gif)) == 21
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["video", str(exp / "ours-foveal-s0"), "--target", "nose"])
    assert exc.value.code == 2 and "not one of the run's targets" in capsys.readouterr().err


@pytest.mark.timeout(900)  # Ray's workers run at low priority: on a loaded machine this takes minutes
@pytest.mark.xdist_group("ray")  # it starts Ray (conftest.py)
def test_a_parallel_sweep_that_fails_reruns_only_its_unfinished_jobs(tmp_path, capsys):
    """The occluder sweep's two seeds as parallel Ray tasks: the first attempt's s1 cannot
    write its directory, so the sweep fails after s0 finishes (with the traceback, as a
    failure it did not classify, and the advice to rerun); the rerun does only s1."""
    occ = tmp_path / "occluder"
    occ.mkdir()
    (occ / "occluder-s1").write_text("in the way")
    parallel = ["experiment", "occluder", "--out", str(occ), "--seeds", "2", "--parallel-jobs", "2", "--no-report", *TINY]
    with pytest.raises(SystemExit) as exc:
        main(parallel)
    err = capsys.readouterr().err
    assert exc.value.code == 1 and "rerun the same command" in err and "Traceback" in err and "this is a bug" in err
    first = json.loads((occ / "experiment.json").read_text())
    assert first["jobs"] == {"occluder-s0": "done", "occluder-s1": "pending"}
    s0_done = (occ / "occluder-s0" / "eval" / "agent.json").stat().st_mtime_ns
    (occ / "occluder-s1").unlink()
    main(parallel)
    status = json.loads((occ / "experiment.json").read_text())
    assert status["jobs"] == {"occluder-s0": "done", "occluder-s1": "done"}
    assert (occ / "occluder-s0" / "eval" / "agent.json").stat().st_mtime_ns == s0_done, "a finished job was run again"
    assert set(status["runs"]) == {"occluder-s0", "occluder-s1"}  # kept across the rerun
    assert all(run["pid"] != os.getpid() for run in status["runs"].values())  # Ray workers ran them


def test_a_parallel_sweep_shows_where_its_running_jobs_are(tmp_path):
    """The line a parallel sweep shows: each job's last recorded env steps of its budget, read
    from its metrics even while a record is half written; a job without metrics is running."""
    from looking.experiment import Job, jobs_progress, last_env_steps
    from looking.presets import PRESETS

    run = tmp_path / "a-s0"
    run.mkdir()
    metrics = run / "metrics.jsonl"
    metrics.write_text("".join(json.dumps({"kind": "episode", "env_steps": n}) + "\n" for n in (60, 120)) + '{"kind": "epis')
    assert last_env_steps(metrics) == 120 and last_env_steps(tmp_path / "none.jsonl") is None
    base = PRESETS["smoke"]
    jobs = [Job("a-s0", "ours", "foveal", 0, base), Job("blind-s0", "blind", "foveal", 0, base)]
    assert jobs_progress(tmp_path, jobs) == f"a-s0 120/{base.total_env_steps:,} steps, blind-s0 running"


def test_a_still_job_stopped_before_the_oracles_result_gets_one(tmp_path, monkeypatch):
    """Blind's result and every pose file written but no Oracle result (stopped in between):
    rerunning the experiment's still job writes the Oracle's result from the pose files
    without training a row again."""
    from looking.evaluation import still_rows
    from looking.presets import PRESETS

    monkeypatch.setattr(baselines, "ORACLE_POSES", baselines.ORACLE_POSES[:2])

    def no_training(*args, **kwargs):
        raise AssertionError("a row was trained again")

    monkeypatch.setattr(still_rows, "train_still_rows", no_training)
    job = next(j for j in plan("table1", PRESETS["smoke"], seeds=1, cameras=("foveal",)) if j.method == "still")
    blind, oracle = (tmp_path / d for d in job.still_directories)
    result = {"per_target": {"a": {"end_L": [1.0]}}, "summary": {"a": {"end_L": 1.0}}, "env_steps": 1, "updates": 1}
    (blind / "eval").mkdir(parents=True)
    (blind / "eval" / "agent.json").write_text(json.dumps(result))
    (oracle / "poses").mkdir(parents=True)
    for k in range(2):
        (oracle / "poses" / f"{k}.json").write_text(json.dumps({**result, "summary": {"a": {"end_L": 2.0 - k}}}))
    assert not job.done(tmp_path)
    experiment_module._run_job(job, tmp_path / job.directory, 1, False)
    assert job.done(tmp_path)
    assert json.loads((oracle / "eval" / "agent.json").read_text())["best_pose"]["a"]["pose_index"] == 1


def test_the_demo_evaluates_an_occluder_run_with_its_board_hidden_too(tmp_path):
    """For a run trained with the board, the demo's extra evaluations include its agent on the
    same episodes with each board hidden (the board-detour test's second half)."""
    import dataclasses

    from looking.presets import PRESETS
    from looking.training import train

    smoke = PRESETS["smoke"]
    cfg = dataclasses.replace(smoke, env=smoke.env.replace(occluder=True), total_env_steps=40)
    train(cfg, tmp_path / "ours-s0", progress=False)
    experiment_module._evaluate_demo_policies(tmp_path, [0], episodes_per_target=1)
    hidden = json.loads((tmp_path / "ours-s0" / "eval" / "agent-hidden.json").read_text())
    random = json.loads((tmp_path / "ours-s0" / "eval" / "random.json").read_text())
    assert hidden["hide_occluder"] and hidden["policy"] == "agent"
    for name, rec in hidden["per_target"].items():
        assert not any(map(any, rec["occluded"]))
        assert rec["hand_digest"] == random["per_target"][name]["hand_digest"]  # the same episodes
