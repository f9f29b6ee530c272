"""Every entry point runs from the command line (CleanRL's smoke tests)."""

from __future__ import annotations

import json
import subprocess
import sys

import imageio.v3 as iio
import pytest

from looking.cli import main


def test_view_writes_png(tmp_path):
    out = tmp_path / "fig" / "view.png"
    main(["view", "--out", str(out), "--env.camera.kind", "conventional"])
    img = iio.imread(out)
    assert img.ndim == 3 and img.shape[0] > 400 and img.shape[1] > 800
    assert not list(out.parent.glob("*.tmp.png"))  # written atomically


def test_sensors_lists_paper_targets(capsys):
    main(["sensors"])
    text = capsys.readouterr().out
    for name in ("little_finger_touch", "forefinger_root", "thumb_root", "wrist_flexion", "wrist_deviation", "touch:lftip_tip"):
        assert name in text


def test_bench_env_json():
    proc = subprocess.run(
        [sys.executable, "-m", "looking.cli", "bench", "env", "--steps", "20", "--naive-steps", "2"],
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    )
    result = json.loads(proc.stdout)
    for key in ("foveal_steps_per_s", "conventional_steps_per_s", "physics_steps_per_s", "naive_steps_per_s", "gl_renderer"):
        assert key in result
    assert all(result[k] > 0 for k in ("foveal_steps_per_s", "conventional_steps_per_s", "physics_steps_per_s", "naive_steps_per_s"))
    assert "GL_RENDERER" in proc.stderr  # the renderer in use is logged


def test_bad_flag_fails_cleanly():
    with pytest.raises(SystemExit) as exc:
        main(["view", "--env.camera.resolution", "0"])
    assert exc.value.code != 0


def test_bench_learner_and_replay_json(capsys):
    main(["bench", "learner", "--preset", "smoke", "--batch-size", "4", "--updates", "2"])
    result = json.loads(capsys.readouterr().out)
    for camera in ("conventional", "foveal"):
        assert result[camera]["updates_per_s"] > 0 and result[camera]["bf16_updates_per_s"] > 0
        assert result[camera]["relabel_updates_per_s"] > 0 and result[camera]["relabel_cost"] > 0
        assert result[camera]["ema_updates_per_s"] > 0 and result[camera]["ema_cost"] > 0
        assert result[camera]["predictor_only_updates_per_s"] > 0
        assert result[camera]["shift_slices_ms"] > 0 and result[camera]["shift_gather_ms"] > 0
    assert result["machine"]["cpus_usable"] >= 1 and isinstance(result["machine"]["cpu_bf16"], bool)  # where it ran
    main(["bench", "replay", "--capacity", "2000", "--batch-size", "16"])
    result = json.loads(capsys.readouterr().out)
    assert result["bytes_per_transition_over_frame"] <= 1.1 and result["sample_ms"] > 0


def test_bench_rows_times_the_still_rows_alone_and_from_one_hand(capsys):
    """Rows per hour both ways from the same timings: the grouped collection shares the
    physics, so it takes less time than the rows' own worlds, and the fit is the same."""
    main(["bench", "rows", "--preset", "smoke", "--steps", "1", "--updates", "2"])
    result = json.loads(capsys.readouterr().out)
    collect, per_hour = result["collect_s_per_episode_all_rows"], result["rows_per_hour"]
    assert result["rows"] == 7 and collect["grouped"] < collect["alone"]
    assert per_hour["new"] >= per_hour["old"] > 0 and per_hour["one_hand_alone"] > 1 and 0 < result["fit_share_new"] < 1
    hours = result["hours_for_the_rows_of_one_seed"]
    assert hours["alone_run_budget"] > hours["grouped_run_budget"] >= hours["grouped_preset_budget"] > 0


def test_bench_train_times_each_variant_asked_for_once_and_names_its_departures(capsys):
    """bench train runs each asked variant once (a repeat is one run), with the shares and
    rates that docs/benchmarks.md reports, and each variant's ratio to the preset's own run."""
    smoke = ["bench", "train", "--preset", "smoke", "--steps", "40", "--threads", "1"]
    # (the hand model's own 2 ms is the smoke preset's step, so asking for it keeps the plain name)
    main([*smoke, "--physics-timestep", "0.002", "0.004", "0.002"])
    result = json.loads(capsys.readouterr().out)
    assert set(result) == {"preset", "steps", "seed", "threads", "machine", "smoke", "smoke-ts4", "speedup_smoke-ts4_over_smoke"}
    assert result["threads"] == 1
    for name in ("smoke", "smoke-ts4"):
        r = result[name]
        assert r["agent_steps_per_s"] > 0 and r["updates"] > 0 and 0 < r["learning_share"] <= 1 and 0 < r["acting_share"] < 1
    # the same updates whatever the physics step (the limiter counts env steps)
    assert result["smoke"]["updates"] == result["smoke-ts4"]["updates"]
    with pytest.raises(SystemExit):
        main(["bench", "train", "--physics-timestep", "0.003"])


def test_experiment_passes_the_warp_backend_to_every_run(monkeypatch, tmp_path, capsys):
    import looking.experiment

    seen = {}

    def fake_run_experiment(name, path, preset, seeds, actors, episodes, **kwargs):
        seen.update(name=name, preset=preset, **kwargs)
        return {"jobs": 0}

    monkeypatch.setattr(looking.experiment, "run_experiment", fake_run_experiment)
    main(["experiment", "demo", "--backend", "warp", "--num-worlds", "8", "--no-report", "--out", str(tmp_path)])
    assert seen["overrides"] == {"backend": "warp", "num_worlds": 8} and seen["preset"] == "cpu-demo"
    main(["experiment", "demo", "--no-report", "--total-env-steps", "100", "--out", str(tmp_path)])
    assert seen["overrides"] == {"total_env_steps": 100}
    # --env.* flags change the preset's environment (the experiment's default preset, or --preset's)
    main(["experiment", "demo", "--no-report", "--env.reset-distance", "0.2", "0.4", "--out", str(tmp_path)])
    from looking.presets import PRESETS

    assert seen["overrides"] == {"env": PRESETS["cpu-demo"].env.replace(reset_distance=(0.2, 0.4))}
    main(["experiment", "demo", "--preset", "cpu-gripper", "--env.reset-distance", "0.2", "0.4", "--no-report", "--out", str(tmp_path)])
    env = seen["overrides"]["env"]
    assert env.subject == "fetch_gripper" and env.reset_distance == (0.2, 0.4) and env.reset_azimuth == PRESETS["cpu-gripper"].env.reset_azimuth
    with pytest.raises(SystemExit) as exc:  # a bad value gets the one-line error, naming the flag
        main(["experiment", "demo", "--env.reset-distance", "0.2", "--out", str(tmp_path)])
    assert exc.value.code == 2 and "--env.reset-distance" in capsys.readouterr().err
