"""Table 1's arithmetic on fixed numbers, the report's inputs and errors, baseline configs."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import shutil

import numpy as np
import pytest

from looking.analysis.paper_figures import binned_band
from looking.analysis.table import (
    build_table,
    find_results,
    mean_ci,
    neighbour_steps,
    same_episodes,
    steps_markdown,
    to_csv,
    to_markdown,
    welch_p,
)
from looking.evaluation.baselines import predictor_updates
from looking.evaluation.methods import method_config, method_of
from looking.presets import PRESETS
from looking.training.curves import episode_series

SENSORS = ("a", "b")


def _result(method: str, camera: str, seed: int, end_l: dict[str, list[float]]) -> dict:
    return {"method": method, "camera": camera, "seed": seed, "per_target": {s: {"end_L": v} for s, v in end_l.items()}}


def test_mean_ci_and_welch_on_known_values():
    mean, half = mean_ci([1.0, 2.0, 3.0])
    assert mean == 2.0 and half == pytest.approx(1.96)  # std (ddof 1) of 1, 2, 3 is 1
    assert math.isnan(mean_ci([5.0])[1])
    # t = -3 / sqrt(2/3) = -3.674 with 4 degrees of freedom (Welch = Student here)
    assert welch_p([1, 2, 3], [4, 5, 6]) == pytest.approx(0.021312, abs=1e-6)
    assert welch_p([1.0, 1.1, 0.9], [1.0, 1.05, 0.95]) == pytest.approx(1.0)
    assert math.isnan(welch_p([1.0], [2.0, 3.0]))
    with pytest.raises(ValueError, match="no values"):
        mean_ci([])


def test_table_aggregates_seeds_and_marks_significance():
    results = []
    for seed, (o, b, r) in enumerate([(1.0, 2.0, 1.0), (1.1, 2.1, 1.05), (0.9, 1.9, 0.95)]):
        # each seed's value is the mean over its episodes
        results.append(_result("ours", "foveal", seed, {"a": [o - 0.1, o + 0.1], "b": [o, o]}))
        results.append(_result("blind", "foveal", seed, {"a": [b, b], "b": [b, b]}))
        results.append(_result("random", "foveal", seed, {"a": [r, r], "b": [r, r]}))
    results.append(_result("oracle", "conventional", 0, {"a": [0.4, 0.6], "b": [0.5, 0.5]}))
    table = build_table(results)
    ours = table.cells[("ours", "foveal")]["a"]
    assert ours.per_seed == pytest.approx([1.0, 1.1, 0.9]) and ours.mean == pytest.approx(1.0)
    assert ours.ci == pytest.approx(1.96 * 0.1)
    blind, random = table.cells[("blind", "foveal")]["a"], table.cells[("random", "foveal")]["a"]
    assert blind.significant and blind.p_vs_ours < 1e-3
    assert not random.significant and random.p_vs_ours == pytest.approx(1.0)
    # one seed: sigma over its episodes, and no Ours with that camera to test against
    oracle = table.cells[("oracle", "conventional")]["a"]
    assert oracle.over == "episodes" and oracle.ci == pytest.approx(1.96 * np.std([0.4, 0.6], ddof=1))
    assert math.isnan(oracle.p_vs_ours) and not oracle.significant
    assert [table.row_name(k) for k in table.rows()] == ["Blind (f)", "Random (f)", "Ours (f)", "Oracle (c)"]

    md = to_markdown(table)
    assert "| Blind (f) [3 seeds] | 2.000 ± 0.196 * |" in md and "Ours (f)" in md
    rows = list(csv.DictReader(io.StringIO(to_csv(table))))
    assert len(rows) == 4 * len(SENSORS)
    blind_a = next(r for r in rows if r["row"] == "Blind (f)" and r["sensor"] == "a")
    assert float(blind_a["mean"]) == pytest.approx(2.0) and blind_a["significant"] == "1" and blind_a["seeds"] == "3"


def test_neighbour_steps_pair_rows_episode_by_episode_and_pool_seeds():
    """Each step is a paired t on the same episodes: a constant per-episode offset is
    significant however noisy the episodes are, which an unpaired test could not say."""
    rng = np.random.default_rng(0)
    results = []
    for seed in (4, 5):
        base = rng.normal(3.0, 1.0, size=6)  # noisy episodes shared by every method of the seed
        digest = list(rng.uniform(0, 100, size=6))
        for method, offset_a, offset_b in (("blind", 0.6, 0.6), ("random", 0.3, 0.3), ("geometric", 0.3, 0.5), ("ours", 0.0, 0.0)):
            r = _result(method, "foveal", seed, {"a": list(base + offset_a), "b": list(base + offset_b)})
            for rec in r["per_target"].values():
                rec["hand_digest"] = digest
            results.append(r)
    steps = {(s.upper, s.lower, s.sensor): s for s in neighbour_steps(results)}
    assert set(steps) == {
        (up, low, x) for up, low in (("blind", "random"), ("random", "geometric"), ("geometric", "ours")) for x in SENSORS
    }
    step = steps[("blind", "random", "a")]
    assert step.seeds == [4, 5] and step.test["n"] == 12 and step.test["mean_diff"] == pytest.approx(0.3) and step.holds
    assert steps[("random", "geometric", "a")].test["mean_diff"] == pytest.approx(0.0) and not steps[("random", "geometric", "a")].holds
    # on sensor b Geometric is 0.2 worse than Random: that step goes the wrong way, however sure
    wrong = steps[("random", "geometric", "b")]
    assert wrong.test["mean_diff"] == pytest.approx(-0.2) and wrong.test["p"] < 1e-6 and not wrong.holds
    md = steps_markdown(list(steps.values()))
    assert "Blind − Random (f) [2 seeds]" in md and "**+0.300" in md
    # the solver's slight coupling of camera and hand (digests 0.3 % apart) still pairs; a
    # seed whose methods played other episodes (10 % apart) is refused, not silently paired
    blind_a = results[0]["per_target"]["a"]
    digest = list(blind_a["hand_digest"])
    blind_a["hand_digest"] = [d * 1.003 for d in digest]
    assert len(neighbour_steps(results)) == len(steps)
    # contact-rich episodes drift further now and then (Geometric on cpu-paper: up to 6 %
    # on 1 of 24 episodes with a median of 0.1 %): two of six drifting 5 % still pair
    blind_a["hand_digest"] = [d * (1.05 if i < 2 else 1.0) for i, d in enumerate(digest)]
    assert len(neighbour_steps(results)) == len(steps)
    blind_a["hand_digest"] = [d * 1.1 for d in digest]
    with pytest.raises(ValueError, match="not the same evaluation episodes"):
        neighbour_steps(results)
    # the same episodes in another order are other episodes, episode by episode
    blind_a["hand_digest"] = digest[1:] + digest[:1]
    with pytest.raises(ValueError, match="not the same evaluation episodes"):
        neighbour_steps(results)


def test_same_episodes_checks_the_median_drift():
    a = np.array([100.0, 200.0, 50.0, 80.0, 120.0])
    assert same_episodes(a, a) and same_episodes(a, a * 1.019)
    assert same_episodes(a, a * np.array([1.3, 0.7, 1.0, 1.0, 1.0]))  # two of five drifted
    assert not same_episodes(a, a * np.array([1.3, 0.7, 1.1, 1.0, 1.0]))  # three did
    assert not same_episodes(a, a[:4]) and same_episodes(np.array([]), np.array([]))


def test_table_rejects_mismatched_or_foreign_results(tmp_path):
    with pytest.raises(ValueError, match="no evaluation results"):
        build_table([])
    with pytest.raises(ValueError, match="disagree on target sensors"):
        build_table([_result("ours", "foveal", 0, {"a": [1.0]}), _result("blind", "foveal", 0, {"b": [1.0]})])
    with pytest.raises(ValueError, match="has no 'method'"):
        build_table([{"camera": "foveal", "per_target": {}}])
    with pytest.raises(FileNotFoundError):
        find_results([tmp_path / "missing"])
    (tmp_path / "x" / "eval").mkdir(parents=True)
    (tmp_path / "x" / "eval" / "agent.json").write_text(json.dumps(_result("ours", "foveal", 0, {"a": [1.0]})))
    found = find_results([tmp_path])
    assert len(found) == 1 and found[0]["path"].endswith("agent.json")


def test_binned_band_means_per_run_then_across_runs():
    runs = [
        (np.array([0.5, 1.5, 2.5, 3.5]), np.array([1.0, 2.0, 3.0, 4.0])),
        (np.array([0.5, 1.5, 2.5, 3.5]), np.array([3.0, 4.0, 5.0, 6.0])),
    ]
    x, mean, half, counts = binned_band(runs, bins=2, x_max=4.0)
    assert x == pytest.approx([1.0, 3.0])
    assert mean == pytest.approx([2.5, 4.5])  # run 1 bins 1.5, 3.5; run 2 bins 3.5, 5.5
    assert half == pytest.approx([1.96 * np.std([1.5, 3.5], ddof=1)] * 2)
    assert list(counts) == [2, 2]


def test_baseline_configs_are_the_papers():
    base = PRESETS["smoke"]
    random = method_config("random", base, "conventional", 3)
    assert random.agent.policy_lr == 0 and random.agent.critic_lr == 0 and random.env.camera.kind == "conventional" and random.seed == 3
    geometric = method_config("geometric", base, "foveal", 0)
    assert geometric.env.yaw_control == "look_at_hand" and geometric.agent.policy_lr == 0
    assert [method_of(c) for c in (random, geometric, method_config("ours", base, "foveal", 0))] == ["random", "geometric", "ours"]
    assert predictor_updates(base) == int(
        base.replay.samples_per_insert * (base.total_env_steps - base.replay.min_size) / base.replay.batch_size
    )
    with pytest.raises(ValueError, match="not a training run"):
        method_config("oracle", base, "foveal", 0)


def test_runs_at_another_resolution_get_rows_of_their_own():
    def at(res: int, value: float) -> dict:
        r = _result("ours", "conventional", 0, {"a": [value], "b": [value]})
        r["config"] = {"env": {"camera": {"resolution": res}}}
        return r

    table = build_table([at(21, 1.0), at(47, 2.0)])
    assert [table.row_name(k) for k in table.rows()] == ["Ours (c)", "Ours (conventional 47 px)"]
    assert table.cells[("ours", "conventional 47 px")]["a"].mean == 2.0


def test_compare_views_pairs_methods_on_the_same_hand_motion():
    """Every method is scored on the same held-out hand motions, the paired differences
    are those of the per-episode errors, and the strata split the random views' episodes."""
    from looking.config import AgentConfig, CameraConfig, EnvConfig, PredictorConfig, ReplayConfig, RunConfig
    from looking.evaluation.baselines import BLIND_POSE
    from looking.evaluation.predictor_only import compare_views

    cfg = RunConfig(
        env=EnvConfig(camera=CameraConfig(kind="conventional"), target_sensors=("wrist_flexion",), episode_seconds=1.0),
        predictor=PredictorConfig(torso_channels=(4,), mlp=(16,)),
        agent=AgentConfig(n_step=1, torso_channels=(4,), policy_mlp=(8,), critic_mlp=(8,)),
        replay=ReplayConfig(capacity=1000, batch_size=8, min_size=10),
    )
    r = compare_views(cfg, {"random": None, "blind": BLIND_POSE}, episodes=3, updates=2, eval_episodes=8, close_m=2.5)
    assert r["hand_motion_paired"]
    random_l, blind_l = np.asarray(r["per_method"]["random"]["end_L"]), np.asarray(r["per_method"]["blind"]["end_L"])
    assert len(random_l) == len(blind_l) == 8
    assert r["paired"]["random-blind"]["mean"] == pytest.approx(float((random_l - blind_l).mean()))
    assert r["summary"]["random"]["end_L"] == pytest.approx(float(random_l.mean()))
    frac = r["strata"]["informative_fraction"]
    assert 0.0 <= frac <= 1.0
    parts = [
        (r["strata"][p]["random"], w)
        for p, w in (("informative", frac), ("uninformative", 1 - frac))
        if r["strata"][p]["random"] is not None
    ]
    assert sum(v * w for v, w in parts) == pytest.approx(float(random_l.mean()))  # the strata partition the episodes


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="needs a machine without CUDA")
def test_predictor_only_training_uses_the_run_device():
    """Blind and Oracle predictors train on ``RunConfig.device`` like the training runs; a
    device this machine lacks is a clear error before any episode is collected."""
    import dataclasses

    from looking.evaluation.predictor_only import train_predictor_only

    cfg = dataclasses.replace(PRESETS["smoke"], device="cuda")
    with pytest.raises(ValueError, match="CUDA is not available"):
        train_predictor_only(cfg, episodes=1, updates=1)


def test_predictor_only_training_shows_its_progress(capsys):
    """The Blind and Oracle fits run for most of an hour at a preset's budget: they show bars
    for the collection and the fit, labelled with the pose."""
    from looking.evaluation.predictor_only import train_predictor_only

    cfg = _fixed_smoke()
    calls = []  # after_update: a learning curve from one fit (scripts/probe_views.py alone)
    learner = train_predictor_only(
        cfg, episodes=2, updates=3, progress=True, desc="oracle pose 1/6", after_update=lambda done, lr: calls.append((done, lr.updates))
    )
    err = capsys.readouterr().err
    assert "oracle pose 1/6: collect" in err and "oracle pose 1/6: fit" in err
    assert learner.updates == 3
    assert calls == [(1, 1), (2, 2), (3, 3)]  # after each update, with the count done


def _fixed_smoke(seed: int = 0):
    cfg = dataclasses.replace(PRESETS["smoke"], seed=seed)
    return dataclasses.replace(cfg, env=cfg.env.replace(camera_pose=(0.0, 0.35, 0.3, 0.0)))


def _predictor_weights(learner):
    return {k: v.clone() for k, v in learner.predictor.state_dict().items()}


@pytest.mark.parametrize("stop_at", ["collect", "fit"])
def test_an_interrupted_predictor_job_continues_to_the_same_predictor(tmp_path, monkeypatch, stop_at):
    """Blind and each Oracle pose take most of an hour: Ctrl-C during the collection or the
    fit checkpoints the job, and the same call again continues it to the predictor that an
    uninterrupted job gives, bit for bit (episodes, sampler, shifts and Adam all restored)."""
    import os
    import signal

    import torch

    import looking.evaluation.predictor_only as po

    cfg = _fixed_smoke()
    cfg = dataclasses.replace(cfg, predictor=dataclasses.replace(cfg.predictor, augment_shift=1))  # shifts draw on torch's generator
    whole = _predictor_weights(po.train_predictor_only(cfg, episodes=3, updates=6, seed=4))

    real_episode = po.run_episode
    played = []

    def episode_then_ctrl_c(*args, **kwargs):
        out = real_episode(*args, **kwargs)
        played.append(1)
        if stop_at == "collect" and len(played) == 2:
            os.kill(os.getpid(), signal.SIGINT)  # as Ctrl-C: the handler asks the job to stop
        return out

    def ctrl_c_at_update_3(done, learner):
        if stop_at == "fit" and done == 3 and len(played) == 3:
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(po, "run_episode", episode_then_ctrl_c)
    state = tmp_path / "partial"
    with pytest.raises(KeyboardInterrupt, match="run the same command again"):
        po.train_predictor_only(cfg, episodes=3, updates=6, seed=4, state_dir=state, checkpoint_every_s=1e9, after_update=ctrl_c_at_update_3)
    assert (state / "job.json").is_file() and list((state / "checkpoints").glob("step_*"))
    torch.manual_seed(123)  # the global generator is restored from the checkpoint, not reused
    resumed = po.train_predictor_only(cfg, episodes=3, updates=6, seed=4, state_dir=state, checkpoint_every_s=1e9)
    assert len(played) == 3  # no episode played twice: the collection continued where it stopped
    assert resumed.updates == 6
    for name, value in _predictor_weights(resumed).items():
        assert torch.equal(value, whole[name]), name
    with pytest.raises(Exception, match="other settings"):  # the directory belongs to that job
        po.train_predictor_only(cfg, episodes=3, updates=7, seed=4, state_dir=state)


def test_a_predictor_job_started_before_a_new_config_field_still_continues(tmp_path):
    """A job directory written before a config field existed (its job.json lacks the field)
    is the same job when the field is at its default, and another job when it is not."""
    import json

    import looking.evaluation.predictor_only as po

    cfg = _fixed_smoke()
    config = po.config_to_dict(cfg)
    del config["agent"]["eval_ema_rate"]  # as a job from before that field
    state = tmp_path / "partial"
    state.mkdir()
    fingerprint = {"config": config, "episodes": 3, "updates": 6, "seed": 4, "camera_policy": "zero"}
    (state / "job.json").write_text(json.dumps(fingerprint))
    po.claim(state, {**fingerprint, "config": po.config_to_dict(cfg)})  # accepted
    changed = dataclasses.replace(cfg, agent=dataclasses.replace(cfg.agent, eval_ema_rate=1e-3))
    with pytest.raises(Exception, match="other settings"):
        po.claim(state, {**fingerprint, "config": po.config_to_dict(changed)})


def test_a_finished_blind_job_removes_its_checkpoints(tmp_path):
    """The checkpoints of a predictor-only job hold its episodes (about a GB at a preset's
    budget): once the job's result is written they are removed."""
    from looking.evaluation.baselines import run_baseline

    out = tmp_path / "blind"
    cfg = dataclasses.replace(PRESETS["smoke"], total_env_steps=120)
    path = run_baseline("blind", cfg, "conventional", 0, out, episodes_per_target=1, progress=False)
    assert path.is_file() and not (out / "partial").exists()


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


def test_paper_table_shows_only_the_columns_asked_for():
    from looking.analysis.table import paper_markdown

    md = paper_markdown(("wrist_flexion", "wrist_deviation"))
    assert md.splitlines()[0] == "| paper | wrist_flexion | wrist_deviation |"
    blind = next(line for line in md.splitlines() if line.startswith("| Blind (c)"))
    assert blind == "| Blind (c) | 3.84 ± 0.059 | 4.08 ± 0.051 |"
    assert "none of these" in paper_markdown(("joint:LFJ0",))


def test_time_to_effect_scans_milestones_and_finds_the_first_passing_point(tmp_path, capsys):
    import dataclasses

    from looking.analysis.effect import effect_at, effect_markdown, time_to_effect
    from looking.presets import PRESETS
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
        rec = {"improvement": imps, "end_camera_pos": ends, "end_visible": seen}
        return {"per_target": {"t": rec}, "checkpoint": "c", "env_steps": 1, "wall_s": 2.0, "updates": 3}

    good = {"agent": result([1.0, 1.1, 0.9, 1.2]), "random": result([0.0, 0.1, -0.1, 0.05]), "zero": result([0.0, 0.02, 0.01, 0.0])}
    assert effect_at(good)["passes"]
    where = effect_at(good)["per_target"]["t"]
    assert where["ends_at"] == [1.0, 0.0, 0.0] and where["end_spread_m"] == 1.0 and where["end_in_view"] == 0.75
    worse = dict(good, zero=result([1.5, 1.6, 1.4, 1.7]))
    assert not effect_at(worse)["passes"]

    # with targets given, only those must pass (a paper-world run judged on its wrist targets)
    def two(imps_t, imps_u):
        return {
            "per_target": {t: {"improvement": imps, "end_camera_pos": ends, "end_visible": seen} for t, imps in (("t", imps_t), ("u", imps_u))},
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


def test_an_oracle_sweep_splits_over_processes(tmp_path, monkeypatch, capsys):
    """--poses computes a share of the sweep; the share that completes it writes the result,
    from every pose's file, and no pose is computed twice."""
    from looking.cli import main
    from looking.evaluation import baselines

    computed = []

    def fake_pose(cfg, episodes_per_target, seed, progress, desc="", state_dir=None):
        k = len(computed)
        computed.append(cfg.env.camera_pose)
        end_l = {"a": 3.0 - k, "b": 1.0 + k}  # pose 2 is best for a, pose 0 for b
        return {
            "per_target": {s: {"end_L": [v]} for s, v in end_l.items()},
            "summary": {s: {"end_L": v} for s, v in end_l.items()},
            "env_steps": 10,
            "updates": 2,
        }

    monkeypatch.setattr(baselines, "evaluate_fixed_pose", fake_pose)
    poses = baselines.ORACLE_POSES[:3]
    out = tmp_path / "oracle"
    base = PRESETS["smoke"]
    assert baselines.run_baseline("oracle", base, "foveal", 0, out, 1, progress=False, poses=poses, pose_indices=(0, 1)) is None
    assert sorted(p.name for p in (out / "poses").iterdir()) == ["0.json", "1.json"] and not (out / "eval").exists()
    path = baselines.run_baseline("oracle", base, "foveal", 0, out, 1, progress=False, poses=poses, pose_indices=(2,))
    result = json.loads(path.read_text())
    assert len(computed) == 3 and result["env_steps"] == 30
    assert {s: b["pose_index"] for s, b in result["best_pose"].items()} == {"a": 2, "b": 0}
    # a share run with other settings (here: 2 episodes per target) is refused, not mixed in
    (out / "eval" / "agent.json").unlink()
    odd = json.loads((out / "poses" / "1.json").read_text())
    odd["per_target"]["a"]["end_L"] *= 2
    (out / "poses" / "1.json").write_text(json.dumps(odd))
    with pytest.raises(ValueError, match="disagree on budget, targets or episodes"):
        baselines.run_baseline("oracle", base, "foveal", 0, out, 1, progress=False, poses=poses, pose_indices=(2,))
    with pytest.raises(ValueError, match="pose indices \\[7\\] are out of range"):
        baselines.run_baseline("oracle", base, "foveal", 0, tmp_path / "o2", 1, progress=False, poses=poses, pose_indices=(7,))
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["baseline", "blind", "--poses", "1", "--out", str(tmp_path / "b")])
    assert exc.value.code == 2 and "--poses is the oracle's" in capsys.readouterr().err
    # the CLI says what is left
    monkeypatch.setattr(baselines, "ORACLE_POSES", poses)
    main(["baseline", "oracle", "--poses", "1", "--out", str(tmp_path / "o3"), "--no-progress"])
    assert json.loads(capsys.readouterr().out) == {"out": str(tmp_path / "o3"), "method": "oracle", "poses_done": [1], "poses_left": [0, 2]}


def test_episode_series_follows_the_given_target_order_not_the_first_episodes():
    """A run whose first episode served deviation must still list flexion first when told: the
    curve tables read "flexion / deviation" from the first two keys."""
    records = [
        {"kind": "update", "env_steps": 0},
        {"kind": "episode", "env_steps": 60, "target": "dev", "improvement/dev": 0.5},
        {"kind": "episode", "env_steps": 120, "target": "flex", "improvement/flex": 0.25},
        {"kind": "episode", "env_steps": 180, "target": "touch", "improvement/touch": 0.0},
        {"kind": "episode", "env_steps": 240, "target": "dev", "improvement/dev": 0.75},
    ]
    assert list(episode_series(records, "improvement")) == ["dev", "flex", "touch"]  # first episodes' order
    series = episode_series(records, "improvement", ("flex", "dev", "absent"))
    assert list(series) == ["flex", "dev", "touch"]  # the given order, unlisted ones after, absent ones left out
    np.testing.assert_array_equal(series["dev"][0], [60, 240])
    np.testing.assert_array_equal(series["dev"][1], [0.5, 0.75])
