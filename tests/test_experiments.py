"""Every script under experiments/ runs on what looking writes and gives its output (the committed
results and a short run serve as inputs; no value of theirs is checked).

Each script runs as ``python experiments/SCRIPT ARGS`` would run it (``runpy`` as ``__main__``,
with that ``sys.argv``), but in the test's process: a fresh interpreter per call would spend
seconds importing torch and MuJoCo again, most of these scripts' time at the tests' sizes."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import runpy
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = ROOT / "experiments"
RESULTS = ROOT / "docs" / "results"


def _script(script: str, *args: str) -> tuple[object, str, str]:
    """Run ``experiments/script`` with ``args`` as its command line; its exit code (None: it
    returned), standard output and standard error (where a ``SystemExit`` message goes)."""
    out, err, code = io.StringIO(), io.StringIO(), None
    argv = sys.argv
    sys.argv = [str(EXPERIMENTS / script), *args]
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            runpy.run_path(str(EXPERIMENTS / script), run_name="__main__")
    except SystemExit as exc:
        code = exc.code
        if not isinstance(code, int | None):  # SystemExit("message"): the interpreter prints it and exits 1
            err.write(f"{code}\n")
    finally:
        sys.argv = argv
    return code, out.getvalue(), err.getvalue()


def _run(script: str, *args: str) -> str:
    """The script's standard output; it must succeed."""
    code, out, err = _script(script, *args)
    assert code in (None, 0), err[-3000:]
    return out


def _fails(script: str, *args: str) -> str:
    """The script's standard error; it must fail."""
    code, _, err = _script(script, *args)
    assert code not in (None, 0), "the script succeeded"
    return err


def test_oracle_sweep_table_on_the_committed_sweep():
    out = _run("oracle_sweep_table.py", str(RESULTS / "cpu-paper" / "table1-seed4"))
    assert "poses measured: [0, 1, 2, 3, 4, 5] of 6" in out and "| 0: (0.00, 0.35, 0.30, 0.00) |" in out


def test_plot_time_to_effect_on_committed_scans(tmp_path):
    scans = sorted(str(p) for p in (RESULTS / "ten-minutes" / "physics-step").glob("s4f-s*-time_to_effect-ema.json"))
    out = _run("plot_time_to_effect.py", str(tmp_path / "tte.png"), *scans[:2])
    assert (tmp_path / "tte.png").stat().st_size > 1000 and "| run | first passing" in out


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """A smoke run of 240 steps with a milestone every 100, shared by the scripts that read a trained run."""
    from looking.presets import PRESETS
    from looking.training import train

    run = tmp_path_factory.mktemp("short") / "run"
    train(dataclasses.replace(PRESETS["smoke"], total_env_steps=240, milestone_every_steps=100), run, progress=False)
    return run


def test_curve_table_on_a_short_run(short_run):
    run = short_run
    out = _run("curve_table.py", str(run))
    assert "little_finger_touch" in out or "wrist" in out, out


def test_still_rows_curve_evaluates_every_row_at_every_count_on_the_same_episodes(tmp_path, monkeypatch, capsys):
    out = tmp_path / "curve.json"
    text = _run(
        "still_rows_curve.py", "--preset", "smoke", "--rows", "blind", "near", "--episodes", "1", "--updates", "2",
        "--pose", "near", "0.0", "0.4", "0.25", "0.0",
        "--at", "1", "2", "--episodes-per-target", "2", "--targets", "wrist_flexion", "--out", str(out),
    )
    import json

    result = json.loads(out.read_text())
    assert set(result["points"]) == {"1", "2"} and set(result["points"]["2"]) == {"blind", "near"}
    assert result["poses"] == {"near": [0.0, 0.4, 0.25, 0.0]}
    blind, near = (result["points"]["2"][r]["wrist_flexion"] for r in ("blind", "near"))
    assert len(blind["end_L"]) == 2 and blind["hand_digest"] == near["hand_digest"]  # the same episodes
    assert "### after 2 updates" in text and "- blind - near: wrist_flexion:" in text
    assert set(result["against_last"]) == {"1"} and set(result["against_last"]["1"]) == {"blind: wrist_flexion", "near: wrist_flexion"}
    assert "- near: wrist_flexion: this count - the last:" in text

    # A probe row (the random view with another shift) against the first curve's Blind, not
    # refitted; the difference split by whether the random view shows the target at the end.
    probe = tmp_path / "probe.json"
    _run(
        "still_rows_curve.py", "--preset", "smoke", "--rows", "random-s4", "--shift", "random", "4", "--episodes", "1",
        "--updates", "2", "--at", "1", "2", "--episodes-per-target", "2", "--targets", "wrist_flexion",
        "--reference", str(out), "blind", "--out", str(probe),
    )
    result = json.loads(probe.read_text())
    assert result["rows"] == ["blind", "random-s4"] and result["variants"] == {"random-s4": {"augment_shift": 4}}
    assert result["points"]["2"]["blind"] == json.loads(out.read_text())["points"]["2"]["blind"]
    split = result["by_view"]["random-s4"]["2"]["wrist_flexion"]
    seen = result["points"]["2"]["random-s4"]["wrist_flexion"]["end_visible"]
    assert set(split) == {"in view", "out of view"} and len(seen) == 2
    import importlib.util

    spec = importlib.util.spec_from_file_location("still_rows_curve", EXPERIMENTS / "still_rows_curve.py")
    script = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "still_rows_curve", script)  # its dataclasses look their module up
    spec.loader.exec_module(script)
    # Two rows of it: the first is the one every row is paired against.
    both = tmp_path / "both.json"
    _run(
        "still_rows_curve.py", "--preset", "smoke", "--rows", "random", "--episodes", "1", "--updates", "2", "--at", "2",
        "--episodes-per-target", "2", "--targets", "wrist_flexion", "--reference", str(out), "near", "blind", "--out", str(both),
    )
    result = json.loads(both.read_text())
    assert result["rows"] == ["near", "blind", "random"] and set(result["differences"]["2"]) == {"near - blind: wrist_flexion", "near - random: wrist_flexion"}
    with pytest.raises(SystemExit, match="--reference: preset smoke, seed 0, 1 training episodes"):  # before any work
        script.curve("smoke", ["random"], 1, 2, [2], 1, 2, None, reference=(json.loads(out.read_text()), "blind"))
    old_file = json.loads(out.read_text())
    del old_file["against_last"]  # a file written before it was kept: --show adds it and prints
    out.write_text(json.dumps(old_file))
    script.main(["--show", str(out)])
    assert "this count - the last" in capsys.readouterr().out and "against_last" in json.loads(out.read_text())

    # Against the same rows of an earlier curve with another collection: the same held-out
    # episodes, paired per row and target and pooled; another seed's curve is refused.
    larger = tmp_path / "larger.json"
    _run(
        "still_rows_curve.py", "--preset", "smoke", "--rows", "blind", "near", "--episodes", "2", "--updates", "2",
        "--pose", "near", "0.0", "0.4", "0.25", "0.0", "--at", "2", "--episodes-per-target", "2", "--targets", "wrist_flexion",
        "--against", str(out), "--out", str(larger),
    )
    earlier = json.loads(larger.read_text())["against_earlier"]
    assert earlier["episodes"] == 1 and set(earlier["tests"]["2"]) == {"blind: wrist_flexion", "near: wrist_flexion"}
    assert earlier["pooled"]["2"]["n"] == 4
    with pytest.raises(SystemExit, match="--against: preset, seed and held-out episodes"):
        script.against_earlier({**json.loads(larger.read_text()), "seed": 1}, json.loads(out.read_text()))

    # With a state directory the points and the fits are kept: a second call (an interrupted run
    # resumed) refits nothing and gives the same points; other arguments there are refused.
    state = tmp_path / "state"
    first = script.curve("smoke", ["blind", "random"], 1, 2, [1, 2], 0, 2, ("wrist_flexion",), state_dir=state)
    assert (state / "points.json").exists() and (state / "blind" / "job.json").exists()
    again = script.curve("smoke", ["blind", "random"], 1, 2, [1, 2], 0, 2, ("wrist_flexion",), state_dir=state)
    assert again["points"] == first["points"]
    with pytest.raises(SystemExit, match="holds a curve with other arguments"):
        script.curve("smoke", ["blind", "random"], 1, 2, [2], 0, 2, ("wrist_flexion",), state_dir=state)


def test_moving_camera_cost_pairs_the_agent_its_predictor_held_still_and_a_still_trained_one(short_run, tmp_path):
    """The three evaluations (and --spread's still predictor over the agent's box of end views)
    see the same held-out episodes (the script checks every digest), at the agent's own end view
    per target, and give their steps per target; the agent's late motion is measured, and
    --against pairs it with an earlier output's agent, refusing other episodes."""
    import json

    out = tmp_path / "cost.json"
    text = _run(
        "moving_camera_cost.py", str(short_run), "--targets", "wrist_flexion", "wrist_deviation", "--episodes-per-target", "2",
        "--episodes", "1", "--updates", "2", "--milestone", "100", "--spread", "--out", str(out), "--state-dir", str(tmp_path / "state"),
    )
    result = json.loads(out.read_text())
    assert set(result["targets"]) == {"wrist_flexion", "wrist_deviation"} and result["eval_seed"] == result["seed"] + 10_000
    assert result["checkpoint"] == "step_0000000100" and result["env_steps"] == 100  # the milestone asked for, not the latest
    flexion = result["targets"]["wrist_flexion"]
    assert len(flexion["pose"]) == 4 and flexion["agent"]["hand_digest"] == flexion["held"]["hand_digest"] == flexion["still"]["hand_digest"]
    assert flexion["spread"]["hand_digest"] == flexion["held"]["hand_digest"]  # --spread: scored at the end view too
    from looking.config import CAMBOT_RANGES

    assert all(lo <= a < b <= hi for (a, b), (lo, hi) in zip(flexion["spread_box"], CAMBOT_RANGES))
    pairs = ("agent - held", "held - still", "held - spread", "spread - still")
    assert set(result["steps"]) == {f"{t}: {a}" for t in ("wrist_flexion", "wrist_deviation") for a in pairs}
    assert "| wrist_flexion |" in text and not (tmp_path / "state").exists()  # its collection goes once the result is written
    assert "is not a run directory" in _fails("moving_camera_cost.py", str(tmp_path))
    assert "only the evaluated targets" in _fails("moving_camera_cost.py", str(short_run), "--targets", "wrist_flexion", "--spread", "wrist_deviation")
    # the agent's late camera motion per episode: none for the camera held still
    assert len(flexion["agent"]["late_camera_speed"]) == 2 and all(v == 0.0 for v in flexion["held"]["late_camera_speed"])
    assert set(result["late_motion"]["wrist_flexion"]) == {"late_image_motion", "late_camera_speed"}
    # --against: the same run against itself on the same episodes gives 0; a file whose episodes
    # differ (digests) or that scored another count is refused
    args = ("moving_camera_cost.py", str(short_run), "--targets", "wrist_flexion", "wrist_deviation", "--episodes-per-target", "2", "--milestone", "100", "--no-still")
    # (with --spread-from poses: the spread predictor's still episodes take the agent's own end poses in turn)
    spread = ("--spread", "wrist_flexion", "--spread-from", "poses", "--episodes", "1", "--updates", "2")
    text = _run(*args, *spread, "--against", str(out), "--out", str(tmp_path / "paired.json"))
    paired = json.loads((tmp_path / "paired.json").read_text())
    assert paired["steps"]["wrist_flexion: agent - against"]["mean_diff"] == 0.0 and "agent - against" in text
    flexion = paired["targets"]["wrist_flexion"]
    assert paired["spread_from"] == "poses" and "spread_box" not in flexion and "spread" not in paired["targets"]["wrist_deviation"]
    assert len(flexion["spread_poses"]) == 2  # one per held-out episode, the medoid (the typical end view) among them
    assert any(p == pytest.approx(flexion["pose"], abs=1e-4) for p in flexion["spread_poses"])
    assert flexion["spread"]["hand_digest"] == flexion["held"]["hand_digest"]
    result["targets"]["wrist_deviation"]["agent"]["hand_digest"][1] += 1.0
    (tmp_path / "other.json").write_text(json.dumps(result))
    for name, extra, why in (("other.json", (), "differ from this run's"), ("cost.json", ("--episodes-per-target", "3"), "must score")):
        err = _fails(*args, *extra, "--against", str(tmp_path / name))
        assert why in err, err[-2000:]


def test_moving_camera_cost_refits_the_predictor_on_the_saved_replay(short_run, tmp_path):
    """A refit continues the run's predictor on the checkpoint's replay (whole, one target's
    episodes or their second halves) or on fresh episodes of the policy, is scored held still on
    the same episodes and paired with held; the run's own checkpoint is untouched; a milestone,
    which keeps no replay, is refused."""
    import json

    state = short_run / "checkpoints" / "step_0000000240" / "state.pt"
    before = state.read_bytes()
    out = tmp_path / "refit.json"
    text = _run(
        "moving_camera_cost.py", str(short_run), "--targets", "wrist_flexion", "wrist_deviation", "--episodes-per-target", "2",
        "--no-still", "--refit", "2", "--refit-data", "all", "target", "target-late", "policy", "--refit-episodes", "1", "--refit-sigma", "0.3", "--refit-agent", "--out", str(out),
    )
    result = json.loads(out.read_text())
    names = [f"refit-{d}-2" for d in ("all", "target", "target-late", "policy")]  # (more counts than one: the next test)
    assert result["refits"] == names and "refit-policy-2 |" in text and result["refit_sigma"] == 0.3
    for t in ("wrist_flexion", "wrist_deviation"):
        rec = result["targets"][t]
        assert all(rec[n]["hand_digest"] == rec["held"]["hand_digest"] for n in names)
        assert rec["refit-all-2"]["end_L"] != rec["held"]["end_L"]  # two updates moved the predictor
        assert {f"{t}: held - {n}" for n in names} | {f"{t}: agent - {n}-agent" for n in names} <= set(result["steps"])
        assert rec["refit-policy-2-agent"]["hand_digest"] == rec["agent"]["hand_digest"]
    assert state.read_bytes() == before  # the run is not written to
    assert "needs the replay saved with the checkpoint" in _fails("moving_camera_cost.py", str(short_run), "--milestone", "100", "--refit", "1", "--no-still")


def test_subject_in_view_measures_every_subject_and_its_targets():
    import json

    result = json.loads(_run("subject_in_view.py", "--subjects", "fetch_gripper", "humanoid", "--resets", "4"))
    assert set(result) == {"fetch_gripper", "humanoid"}
    assert set(result["humanoid"]["targets"]) == {"right_elbow", "left_knee", "right_hip"}
    assert 0.0 <= result["fetch_gripper"]["any_key_body"]["fraction"] <= 1.0


def test_a_refit_repeats_under_its_seeds(short_run):
    """Two refits of the same run on the same saved replay give the same predictor (the random
    shift's generator is seeded per refit); one refit gives a copy at each count asked for."""
    sys.path.insert(0, str(EXPERIMENTS))
    try:
        import moving_camera_cost as mcc
    finally:
        sys.path.remove(str(EXPERIMENTS))
    import torch

    from looking.evaluation.rollouts import load_run

    cfg, learner, _, checkpoint, env = load_run(short_run)
    shape = env.observation_space["image"].shape
    env.close()
    # a random shift to draw (the smoke preset's predictor has none)
    learner.cfg = dataclasses.replace(cfg, predictor=dataclasses.replace(cfg.predictor, augment_shift=2))
    counts = [mcc.refit(learner, mcc.saved_replay(cfg, checkpoint, shape), [1, 2], cfg.replay.batch_size, "test") for _ in range(2)]
    assert all(set(c) == {1, 2} and c[1].predictor is not c[2].predictor for c in counts)
    a, b = (c[2].predictor.state_dict() for c in counts)
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], learner.predictor.state_dict()[k]) for k in a)  # it did update
    one = counts[0][1].predictor.state_dict()
    assert not all(torch.equal(one[k], a[k]) for k in a)  # the copy at one update is not the one at two
    # the policy's episodes for a refit: noise-free ones repeat; with --refit-sigma its actions are noisy
    still, again, noisy = (mcc.policy_episodes(cfg, learner, 0, 1, 5, sigma) for sigma in (0.0, 0.0, 0.3))
    assert np.array_equal(still.actions, again.actions) and not np.array_equal(still.actions, noisy.actions)
