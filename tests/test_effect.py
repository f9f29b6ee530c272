"""Time to effect: milestone scans, the first and the lasting passing point, several runs' median and worst."""

from __future__ import annotations

import dataclasses
import json
import shutil

import pytest

from looking.presets import PRESETS


def test_stable_from_is_the_first_point_that_passes_at_every_later_one():
    from looking.analysis.effect import effect_markdown, stable_from

    def points(*passes):
        return [{"env_steps": 10 * (i + 1), "passes": p, "per_target": {}} for i, p in enumerate(passes)]

    assert stable_from(points(True, False, True, True))["env_steps"] == 30  # not the first pass, at 10
    assert stable_from(points(True, True, True))["env_steps"] == 10
    assert stable_from(points(True, True, False)) is None  # the last point fails: nothing has lasted
    assert stable_from(points()) is None
    scan = {
        "points": [{"checkpoint": f"step_{i}", "env_steps": s, "wall_s": s / 2, "updates": s, "passes": p, "per_target": {}} for i, (s, p) in enumerate(((10, True), (20, False), (30, True)))],
        "first_passing": {"env_steps": 10, "wall_s": 5.0},
        "stable_from": {"env_steps": 30, "wall_s": 15.0},
    }
    md = effect_markdown(scan)
    assert "first passing: 10 env steps, 5 s" in md and "passing from then on: 30 env steps, 15 s" in md
    del scan["stable_from"]  # a scan written before the field: found from its points
    assert "passing from then on: 30 env steps, 15 s" in effect_markdown(scan)
    scan["points"][-1]["passes"] = False
    assert "passing from then on: none" in effect_markdown(scan)


def test_runs_table_gives_the_median_and_worst_lasting_pass():
    from looking.analysis.effect import runs_markdown

    def scan(*passes):
        points = [{"checkpoint": f"c{i}", "env_steps": 10 * (i + 1), "wall_s": 1.0 * i, "updates": i, "passes": p} for i, p in enumerate(passes)]
        first = next((p for p in points if p["passes"]), None)
        return {"points": points, "first_passing": first}  # (stable_from found from the points)

    md = runs_markdown({"a": scan(True, False, True), "b": scan(False, True, True), "c": scan(True, True, True)})
    assert "| a | 10 | 30 | 2 | 30 |" in md and "| b | 20 | 20 | 1 | 30 |" in md
    assert md.endswith("over 3 runs: median 20 env steps, worst 30 env steps")
    md = runs_markdown({"a": scan(True, False), "b": scan(False, True), "c": scan(True, True)})
    assert "| a | 10 | not reached |  | 20 |" in md and md.endswith("median 20 env steps, worst not reached")


def test_time_to_effect_scans_milestones_and_finds_the_first_passing_point(tmp_path, capsys):

    from looking.analysis.effect import effect_at, effect_markdown, time_to_effect
    from looking.training import train
    from looking.training.checkpoint import milestones

    run = tmp_path / "run"
    smoke = PRESETS["smoke"]
    cfg = dataclasses.replace(
        smoke,
        total_env_steps=80,
        milestone_every_steps=40,
        env=dataclasses.replace(smoke.env, target_sensors=("wrist_flexion",)),
        replay=dataclasses.replace(smoke.replay, min_size=40),  # a few updates before the second milestone
        agent=dataclasses.replace(smoke.agent, eval_ema_rate=1.0),  # (changes nothing learned: test_learner.py)
    )
    train(cfg, run, progress=False)
    assert [p.name for p in milestones(run)] == ["step_0000000040", "step_0000000080"]
    summary = time_to_effect(run, episodes_per_target=2, seed=5, progress=False)
    assert [p["env_steps"] for p in summary["points"]] == [40, 80]
    ends = summary["points"][0]["per_target"]["wrist_flexion"]
    assert len(ends["ends_at"]) == 3 and ends["end_spread_m"] >= 0.0  # where the policy ends
    assert "| wrist_flexion |" in effect_markdown(summary) and f"{ends['ends_at'][0]:.2f}" in effect_markdown(summary)
    # (stable_from's cases are in the test below)
    assert "stable_from" in summary and (summary["points"][-1]["passes"] or summary["stable_from"] is None)
    assert (run / "eval" / "time_to_effect.json").exists() and len(list((run / "eval" / "effect").glob("*.json"))) == 6
    again = time_to_effect(run, episodes_per_target=2, seed=5, progress=False)  # from the cache
    assert again["points"] == summary["points"]
    late = time_to_effect(run, episodes_per_target=2, seed=5, progress=False, from_steps=50)
    assert [p["env_steps"] for p in late["points"]] == [80] and late["from_steps"] == 50
    # the latest scan is time_to_effect.json; each settings' scan keeps its own copy
    assert json.loads((run / "eval" / "time_to_effect.json").read_text())["from_steps"] == 50
    assert json.loads((run / "eval" / "time_to_effect-e2-s5.json").read_text())["points"] == summary["points"]
    assert json.loads((run / "eval" / "time_to_effect-e2-s5-from50.json").read_text())["points"] == late["points"]
    named = time_to_effect(run, episodes_per_target=2, seed=5, progress=False, from_steps=50, targets=("wrist_flexion",))
    assert named["targets"] == ["wrist_flexion"] and len(list((run / "eval" / "effect").glob("*wrist_flexion.json"))) == 3
    # the run's only target, so the same episodes as without the subset
    assert named["points"][0]["per_target"] == late["points"][0]["per_target"]
    with pytest.raises(ValueError, match="not the run's"):
        time_to_effect(run, episodes_per_target=2, seed=5, progress=False, targets=("nose",))
    # looking evaluate --milestone: the first milestone at or after the steps asked for
    from looking.cli import main

    # (by default with the policy the run is judged by: its weight average, named in the file and the result)
    main(["evaluate", str(run), "--milestone", "30", "--episodes-per-target", "1", "--seed", "5"])
    kept = json.loads((run / "eval" / "ema-step_0000000040.json").read_text())
    assert kept["checkpoint"] == "step_0000000040" and kept["env_steps"] == 40 and kept["policy"] == "ema"
    # the same policy as time_to_effect's at that milestone: its first episode of the same seed
    cached = json.loads((run / "eval" / "effect" / "milestones-step_0000000040-agent-e2-s5.json").read_text())
    assert kept["per_target"]["wrist_flexion"]["end_L"] == cached["per_target"]["wrist_flexion"]["end_L"][:1]
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", str(run), "--milestone", "90"])
    assert exc.value.code == 2 and "no milestone at or after 90 env steps; its milestones: 40, 80" in capsys.readouterr().err
    # several runs (here a copy of the same, from its cache): each one's table, then the median and worst
    shutil.copytree(run, tmp_path / "copy")
    capsys.readouterr()
    main(["time-to-effect", str(run), str(tmp_path / "copy"), "--episodes-per-target", "2", "--seed", "5", "--no-progress"])
    out = capsys.readouterr().out
    assert f"## {run}\n" in out and f"## {tmp_path / 'copy'}\n" in out and "passing from then on, over 2 runs: median" in out
    # --policy ema: the weight average stands in for the policy against the same cached
    # baselines; at rate 1 it is the agent itself, so its scan repeats the agent's.
    averaged = time_to_effect(run, episodes_per_target=2, seed=5, progress=False, policy="ema")
    assert summary["points"][-1]["updates"] > 0  # the average has followed some updates
    assert averaged["policy"] == "ema" and [p["per_target"] for p in averaged["points"]] == [p["per_target"] for p in summary["points"]]
    assert len(list((run / "eval" / "effect").glob("*-ema-e2-s5.json"))) == 2
    assert (run / "eval" / "time_to_effect-ema-e2-s5.json").exists()
    assert json.loads((run / "eval" / "time_to_effect-ema.json").read_text())["policy"] == "ema"
    assert json.loads((run / "eval" / "time_to_effect.json").read_text())["policy"] == "agent"
    assert "| ema - random policy |" in effect_markdown(averaged)
    with pytest.raises(ValueError, match="invalid"):
        time_to_effect(run, episodes_per_target=2, seed=5, progress=False, policy="random")
    # a run trained without the average (its config says so): a clear error, nothing written
    saved = json.loads((tmp_path / "copy" / "config.json").read_text())
    saved["agent"]["eval_ema_rate"] = None
    (tmp_path / "copy" / "config.json").write_text(json.dumps(saved))
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", str(tmp_path / "copy"), "--policy", "ema", "--episodes-per-target", "1"])
    assert exc.value.code == 2 and "keeps no average" in capsys.readouterr().err
    assert not (tmp_path / "copy" / "eval" / "ema.json").exists()
    # A run still training: its latest checkpoint is not a milestone; milestones_only leaves it out.
    shutil.rmtree(run / "milestones" / "step_0000000080")
    following = time_to_effect(run, episodes_per_target=2, seed=5, progress=False, milestones_only=True)
    assert [p["env_steps"] for p in following["points"]] == [40] and following["points"][0] == summary["points"][0]

    # the test itself on known numbers: both comparisons must be larger and significant
    ends = [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 0.0, 0.0], [2.0, 0.0, 0.0]]  # mean (1, 0, 0), each 1 m from it
    seen = [[True, True], [False, True], [True, True], [True, False]]  # in view of the widest scale (the first): 3 of 4

    def result(imps):
        rec = {"improvement": imps, "end_camera_pos": ends, "end_visible": seen, "hand_digest": [1.0, 2.0, 3.0, 4.0]}
        return {"per_target": {"t": rec}, "checkpoint": "c", "env_steps": 1, "wall_s": 2.0, "updates": 3}

    good = {"agent": result([1.0, 1.1, 0.9, 1.2]), "random": result([0.0, 0.1, -0.1, 0.05]), "zero": result([0.0, 0.02, 0.01, 0.0])}
    assert effect_at(good)["passes"]
    where = effect_at(good)["per_target"]["t"]
    assert where["ends_at"] == [1.0, 0.0, 0.0] and where["end_spread_m"] == 1.0 and where["end_in_view"] == 0.75
    worse = dict(good, zero=result([1.5, 1.6, 1.4, 1.7]))
    assert not effect_at(worse)["passes"]
    # the per-episode inputs are kept beside each test, so a reader can recompute it
    assert where["episodes"] == {"improvement": {r: good[r]["per_target"]["t"]["improvement"] for r in good}, "hand_digest": [1.0, 2.0, 3.0, 4.0]}
    other = result([0.0, 0.1, -0.1, 0.05])
    other["per_target"]["t"]["hand_digest"] = [1.0, 2.0, 3.0, 4.001]  # one episode another one: refused, not paired
    with pytest.raises(ValueError, match="did not play the same episodes"):
        effect_at(dict(good, random=other))

    # with targets given, only those must pass (a paper-world run judged on its wrist targets)
    def two(imps_t, imps_u):
        return {
            "per_target": {
                t: {"improvement": imps, "end_camera_pos": ends, "end_visible": seen, "hand_digest": [1.0, 2.0, 3.0, 4.0]}
                for t, imps in (("t", imps_t), ("u", imps_u))
            },
            "checkpoint": "c",
            "env_steps": 1,
            "wall_s": 2.0,
            "updates": 3,
        }

    flat = [0.0, 0.01, -0.01, 0.0]
    mixed = {"agent": two([1.0, 1.1, 0.9, 1.2], flat), "random": two(flat, flat), "zero": two(flat, flat)}
    assert not effect_at(mixed)["passes"] and effect_at(mixed, targets=("t",))["passes"]
    with pytest.raises(ValueError, match="not the run's"):
        effect_at(mixed, targets=("v",))
