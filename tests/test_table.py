"""Table 1 from evaluation results: means and intervals over seeds, paired steps between rows, refusals of results that do not pair."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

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
    # one episode of one row whose hand digest differs, by however little, is another
    # episode: the seed is refused (and says how many differ), not paired
    blind_a = results[0]["per_target"]["a"]
    digest = list(blind_a["hand_digest"])
    blind_a["hand_digest"] = [d * (1.0001 if i == 2 else 1.0) for i, d in enumerate(digest)]
    with pytest.raises(ValueError, match="hand digests differ in 1 of 6 episodes"):
        neighbour_steps(results)
    blind_a.pop("hand_digest")  # nor does a file without digests pair
    with pytest.raises(ValueError, match="without hand digests"):
        neighbour_steps(results)
    # the same episodes in another order are other episodes, episode by episode
    blind_a["hand_digest"] = digest[1:] + digest[:1]
    with pytest.raises(ValueError, match="not the same evaluation episodes"):
        neighbour_steps(results)


def test_same_episodes_takes_no_tolerance():
    """The hand's motion does not depend on the camera, so a paired test takes only pairs whose
    every episode has the same digest: one episode off by a thousandth is refused."""
    a = np.array([10.0, 20.0, 30.0, 40.0, 50.0])
    assert same_episodes(a, a.copy()) and same_episodes(np.array([]), np.array([]))
    assert not same_episodes(a, a * np.array([1.0, 1.0, 1.001, 1.0, 1.0]))
    assert not same_episodes(a, a[:4])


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


def test_runs_at_another_resolution_get_rows_of_their_own():
    def at(res: int, value: float) -> dict:
        r = _result("ours", "conventional", 0, {"a": [value], "b": [value]})
        r["config"] = {"env": {"camera": {"resolution": res}}}
        return r

    table = build_table([at(21, 1.0), at(47, 2.0)])
    assert [table.row_name(k) for k in table.rows()] == ["Ours (c)", "Ours (conventional 47 px)"]
    assert table.cells[("ours", "conventional 47 px")]["a"].mean == 2.0


def test_paper_table_shows_only_the_columns_asked_for():
    from looking.analysis.table import paper_markdown

    md = paper_markdown(("wrist_flexion", "wrist_deviation"))
    assert md.splitlines()[0] == "| paper | wrist_flexion | wrist_deviation |"
    blind = next(line for line in md.splitlines() if line.startswith("| Blind (c)"))
    assert blind == "| Blind (c) | 3.84 ± 0.059 | 4.08 ± 0.051 |"
    assert "none of these" in paper_markdown(("joint:LFJ0",))


def test_a_run_judged_by_its_weight_average_enters_the_table_with_that_evaluation(tmp_path):
    """``looking evaluate`` writes ``eval/ema.json`` by default for a run that keeps a weight
    average; the table takes that one (not a raw ``agent.json`` beside it), and a run that
    keeps none its ``agent.json``."""
    import json

    from looking.analysis.table import find_results

    def write(run, name, policy, ema_rate):
        (run / "eval").mkdir(parents=True, exist_ok=True)
        (run / "config.json").write_text(json.dumps({"agent": {"eval_ema_rate": ema_rate}}))
        (run / "eval" / name).write_text(json.dumps({"per_target": {}, "policy": policy}))

    averaged, plain = tmp_path / "averaged", tmp_path / "plain"
    write(averaged, "agent.json", "agent", 4e-4)
    write(averaged, "ema.json", "ema", 4e-4)
    write(plain, "agent.json", "agent", None)
    found = {Path(r["path"]).parent.parent.name: r["policy"] for r in find_results([tmp_path])}
    assert found == {"averaged": "ema", "plain": "agent"}


def test_agent_view_steps_pair_ours_and_the_sweep_with_the_agents_still_view(tmp_path):
    """Ours − the still camera at Ours' end view, and the sweep's best − that view, on each
    target's own episodes pooled over seeds; episodes that differ are refused."""
    from looking.analysis.table import agent_view_markdown, agent_view_steps

    rng = np.random.default_rng(1)
    results = []
    for seed in (4, 5):
        base = rng.normal(3.0, 1.0, size=5)
        digest = list(rng.uniform(0, 100, size=5))
        ours = _result("ours", "foveal", seed, {"a": list(base + 0.4 + rng.normal(0.0, 0.01, size=5))})
        ours["per_target"]["a"]["hand_digest"] = digest
        view = {"pose": [0.0, 0.0, 0.2, 0.0], "end_L": list(base), "hand_digest": digest, "sweep_best": {"pose_index": 0, "end_L": list(base - 0.2 + rng.normal(0.0, 0.01, size=5)), "hand_digest": digest}}
        oracle = _result("oracle", "foveal", seed, {"a": list(base - 0.2)}) | {"agent_views": {"a": view}}
        results += [ours, oracle]
    steps = {(s.upper, s.sensor): s for s in agent_view_steps(results)}
    assert set(steps) == {("ours", "a"), ("sweep", "a")}
    assert steps[("ours", "a")].test["mean_diff"] == pytest.approx(0.4, abs=0.02) and steps[("ours", "a")].test["n"] == 10
    assert steps[("sweep", "a")].test["mean_diff"] == pytest.approx(-0.2, abs=0.02) and steps[("sweep", "a")].seeds == [4, 5]
    md = agent_view_markdown(list(steps.values()))
    assert "| Ours − still at Ours' end view (f) | **+0.4" in md and "The sweep's best still pose − still at Ours' end view (f)" in md
    assert agent_view_steps([r for r in results if r["method"] == "ours"]) == []  # no agent views, no steps
    from looking.analysis.report import _write_table1

    files: list[Path] = []
    table_md, _, _ = _write_table1(results, results, tmp_path, files)
    assert "The Oracle's agent views" in table_md and tmp_path / "table1_agent_views.json" in files
    results[0]["per_target"]["a"]["hand_digest"] = digest[::-1]
    with pytest.raises(ValueError, match="not the same evaluation episodes"):
        agent_view_steps(results)
