"""``looking experiment demo``: the paired tests on known numbers, the pairing check, and the command end to end."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from looking.analysis.demo import analyse_seed, check_paired, paired_t


def test_paired_t_known_values():
    a, b = [1.0, 2.0, 3.0, 4.0], [0.5, 1.0, 2.5, 2.0]
    t = paired_t(a, b)
    d = np.array([0.5, 1.0, 0.5, 2.0])
    assert t["mean_diff"] == pytest.approx(1.0) and t["n"] == 4
    assert t["se"] == pytest.approx(d.std(ddof=1) / 2.0)
    assert t["t"] == pytest.approx(1.0 / (d.std(ddof=1) / 2.0))
    # Two-sided p with 3 degrees of freedom, from the closed-form t CDF for df = 3:
    # F(t) = 1/2 + (x / (1 + x^2) + atan(x)) / pi with x = t / sqrt(3).
    x = t["t"] / math.sqrt(3)
    assert t["p"] == pytest.approx(2 * (0.5 - (x / (1 + x * x) + math.atan(x)) / math.pi), rel=1e-6)
    assert t["p"] == pytest.approx(0.06628, abs=1e-5)
    with pytest.raises(ValueError, match="equally long"):
        paired_t([1.0, 2.0], [1.0])
    same = paired_t([1.0, 2.0], [1.0, 2.0])
    assert same["p"] == 1.0 and same["mean_diff"] == 0.0


def _result(improvement, end_l, starts, digests):
    return {
        "per_target": {
            "wrist_flexion": {
                "improvement": list(improvement),
                "end_L": list(end_l),
                "end_KL": [v - 2.5 for v in end_l],
                "trajectories": [[list(s), [0.0, 0.0, 0.0]] for s in starts],
                "hand_digest": list(digests),
            }
        },
        "summary": {"wrist_flexion": {"improvement": float(np.mean(improvement)), "end_L": float(np.mean(end_l))}},
        "env_steps": 100,
        "updates": 10,
    }


def _seed(rng, agent_gain=0.5, n=30):
    starts = rng.uniform(-1, 1, (n, 3))
    digests = rng.uniform(10, 20, n)
    noise = rng.normal(0, 0.2, n)

    def jitter():
        return noise + rng.normal(0, 0.05, n)

    return {
        "agent": _result(agent_gain + noise, 3.0 + noise, starts, digests),
        "random_policy": _result(jitter(), 3.6 + jitter(), starts, digests),
        "still_camera": _result(0.05 + jitter(), 3.6 + jitter(), starts, digests),
        "random_baseline": _result(jitter(), 3.5 + jitter(), starts, digests),
        "blind": _result(jitter(), 3.8 + jitter(), rng.uniform(-1, 1, (n, 3)), digests),  # Blind's pose is fixed: not compared
    }


def test_analyse_seed_passes_a_clear_effect_and_fails_none():
    rng = np.random.default_rng(0)
    res = analyse_seed(_seed(rng, agent_gain=0.5))
    assert res["paired"] and res["observed"]
    t = res["per_target"]["wrist_flexion"]
    assert t["tests"]["improvement_vs_random_policy"]["p"] < 1e-6
    assert t["end_L"]["blind"] == pytest.approx(3.8 + t["end_L"]["agent"] - 3.0, abs=0.05)
    null = analyse_seed(_seed(np.random.default_rng(1), agent_gain=0.0))
    checks = null["per_target"]["wrist_flexion"]["checks"]
    assert not null["observed"] and not checks["improvement_beats_random_policy"] and not checks["improvement_beats_still_camera"]


def test_unpaired_episodes_are_detected():
    rng = np.random.default_rng(2)
    seed = _seed(rng)
    assert check_paired(seed)
    moved = json.loads(json.dumps(seed))
    moved["random_policy"]["per_target"]["wrist_flexion"]["trajectories"][3][0][0] += 0.1
    assert not check_paired(moved)
    other_hand = json.loads(json.dumps(seed))
    other_hand["blind"]["per_target"]["wrist_flexion"]["hand_digest"][0] += 1.0
    assert not check_paired(other_hand)
    assert not math.isnan(analyse_seed(moved)["per_target"]["wrist_flexion"]["tests"]["end_L_vs_blind"]["p"])
    assert not analyse_seed(moved)["paired"]


@pytest.mark.slow
@pytest.mark.timeout(420)
def test_demo_experiment_end_to_end(tmp_path):
    """The whole command at smoke scale: every job, the two extra policies on the agent's
    episodes (paired), the report with its figures; a rerun does nothing again."""
    from looking.experiment import plan, run_experiment
    from looking.presets import preset_config

    jobs = plan("demo", preset_config("cpu-demo"), 2)
    assert [j.name for j in jobs] == ["ours-s0", "random-s0", "blind-s0", "ours-s1", "random-s1", "blind-s1"]
    assert {j.camera for j in jobs} == {"conventional"}
    out = tmp_path / "demo"
    env = preset_config("cpu-demo").env.replace(episode_seconds=2.0)
    agent = dataclasses.replace(preset_config("smoke").agent, eval_ema_rate=1e-3)  # its time to effect gets a second row
    overrides = {"total_env_steps": 240, "milestone_every_steps": 120, "env": env, "agent": agent}
    result = run_experiment("demo", out, preset="smoke", seeds=1, first_seed=1, episodes_per_target=3, progress=False, overrides=overrides)
    analysis = json.loads((out / "report" / "demo.json").read_text())
    assert result["observed"] == analysis["observed"]
    assert list(analysis["seeds"]) == ["1"]  # --first-seed 1: seed 0 (a tuning seed, say) is not run
    seed1 = analysis["seeds"]["1"]
    assert seed1["paired"] is True
    assert set(seed1["per_target"]) == {"wrist_flexion", "wrist_deviation"}
    for t in seed1["per_target"].values():
        assert set(t["tests"]) == {
            "improvement_vs_random_policy",
            "improvement_vs_still_camera",
            "end_L_vs_random_baseline",
            "end_L_vs_blind",
        }
        assert all(0.0 <= x["p"] <= 1.0 and x["n"] == 3 for x in t["tests"].values())
    effect = analysis["time_to_effect"]["1"]  # each Ours run's milestones were scanned
    assert not (out / "ours-s0").exists()
    assert effect["points"] == 2 and (out / "ours-s1" / "eval" / "time_to_effect.json").exists()
    assert "## Time to effect" in (out / "report" / "demo.md").read_text()
    assert analysis["time_to_effect_ema"]["1"]["points"] == 2 and "| 1 | weight average |" in (out / "report" / "demo.md").read_text()
    for name in ("fig4a_improvement.png", "fig6a_first_last.png", "fig8_camera_positions.png", "demo.md"):
        assert (out / "report" / name).stat().st_size > 0
    behaviours = seed1["behaviours"]  # section 4's tests, from the agent's, random policy's and swapped evaluations
    assert set(behaviours["per_target"]) == {"wrist_flexion", "wrist_deviation"}
    for t in behaviours["per_target"].values():
        assert {"finding_the_hand", "framing", "swapped_target"} <= set(t)
        assert "'visible'" not in t["finding_the_hand"].get("reason", "")  # recorded (the frontal reset rarely starts out of view)
        assert 0.0 <= t["swapped_target"]["test"]["p"] <= 1.0
    assert list(behaviours["viewpoints"]) == ["wrist_flexion vs wrist_deviation"]
    assert "the behaviours of section 4" in (out / "report" / "demo.md").read_text()
    assert "tracking (the paper's open question" in (out / "report" / "demo.md").read_text()
    assert set(seed1["tracking"]["per_target"]) == {"wrist_flexion", "wrist_deviation"}
    assert (out / "report" / "tracking_wrist_flexion.png").stat().st_size > 0
    episodes = json.loads((out / "report" / "episodes-s1.json").read_text())  # the compact evidence
    assert len(episodes["agent"]["per_target"]["wrist_flexion"]["uv_track"]) == 3 and "uv_track" not in episodes["still_camera"]["per_target"]["wrist_flexion"]
    agent = json.loads((out / "ours-s1" / "eval" / "agent.json").read_text())
    swapped = json.loads((out / "ours-s1" / "eval" / "swapped.json").read_text())
    for name, rec in agent["per_target"].items():
        assert [len(v) for v in rec["visible"]] == [11] * 3  # steps 0 to 10 of a 2 s episode
        assert [v[-1] for v in rec["visible"]] == [int(e[0]) for e in rec["end_visible"]]
        assert swapped["per_target"][name]["hand_digest"] == rec["hand_digest"]  # the same episodes, another one-hot
    zero = json.loads((out / "ours-s1" / "eval" / "zero.json").read_text())
    for rec in zero["per_target"].values():  # the still camera never moves
        assert all(np.allclose(t[0], t[-1], atol=1e-4) for t in rec["trajectories"])
    mtime = (out / "ours-s1" / "eval" / "random.json").stat().st_mtime
    run_experiment("demo", out, preset="smoke", seeds=1, first_seed=1, episodes_per_target=3, progress=False, overrides=overrides)
    assert (out / "ours-s1" / "eval" / "random.json").stat().st_mtime == mtime


def test_without_baselines_the_demo_trains_ours_alone_and_judges_the_improvement_only():
    from looking.analysis.demo import analyse_seed
    from looking.experiment import plan
    from looking.presets import preset_config

    assert [j.name for j in plan("demo", preset_config("cpu-demo"), 2, baselines=False)] == ["ours-s0", "ours-s1"]
    results = _seed(np.random.default_rng(0))
    del results["random_baseline"], results["blind"]
    t = analyse_seed(results)["per_target"]["wrist_flexion"]
    assert set(t["checks"]) == {"improvement_beats_random_policy", "improvement_beats_still_camera"} and t["observed"]


def test_demo_defaults_and_help(capsys):
    from looking.cli import main
    from looking.experiment import experiment_default

    assert experiment_default("demo", "preset") == "cpu-demo" and experiment_default("demo", "seeds") == 2
    assert experiment_default("demo", "episodes_per_target") >= 24  # the minimum of paired episodes
    assert experiment_default("table1", "preset") == "smoke"
    with pytest.raises(SystemExit):
        main(["experiment", "--help"])
    assert "demo" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        main(["experiment", "demo", "--preset", "nope"])
    assert exc.value.code == 2 and "unknown --preset" in capsys.readouterr().err


def test_only_the_judged_targets_must_show_the_effect():
    clear, null = _seed(np.random.default_rng(3), agent_gain=0.5), _seed(np.random.default_rng(4), agent_gain=0.0)
    both = json.loads(json.dumps(clear))
    for role, res in both.items():  # a second target with no effect, on the same episodes' shape
        res["per_target"]["touch"] = null[role]["per_target"]["wrist_flexion"]
    null_digests = null["agent"]["per_target"]["wrist_flexion"]["hand_digest"]
    for res in both.values():
        res["per_target"]["touch"]["hand_digest"] = null_digests
    assert not analyse_seed(both)["observed"]
    judged = analyse_seed(both, targets=("wrist_flexion",))
    assert judged["observed"] and judged["judged_targets"] == ["wrist_flexion"]
    assert not judged["per_target"]["touch"]["observed"]  # still tested and reported
