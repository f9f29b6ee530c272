"""The section-4 behaviour tests on records with a known answer, and the swapped one-hot."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from looking.analysis import behaviours as bh
from looking.analysis import stats
from looking.analysis.demo import behaviours_markdown


def test_mcnemar_exact_known_values():
    assert stats.mcnemar_exact(10, 0) == pytest.approx(2 * 0.5**10)
    assert stats.mcnemar_exact(0, 0) == 1.0
    assert stats.mcnemar_exact(3, 3) == pytest.approx(1.0)
    # b = 1, c = 5: 2 * P(X <= 1), X ~ Bin(6, 1/2) = 2 * 7 / 64.
    assert stats.mcnemar_exact(1, 5) == pytest.approx(14 / 64)


def test_energy_distance_separates_shifted_samples_only():
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(30, 3)), rng.normal(size=(30, 3))
    assert stats.energy_distance_test(x, x, permutations=200)["energy_distance"] == pytest.approx(0.0, abs=1e-12)
    same = stats.energy_distance_test(x, y, permutations=500)
    shifted = stats.energy_distance_test(x, y + [2.0, 0.0, 0.0], permutations=500)
    assert same["p"] > 0.05 and shifted["p"] < 0.01 and shifted["energy_distance"] > same["energy_distance"]
    assert shifted["p"] >= 1 / 501  # the observed labelling counts
    with pytest.raises(ValueError, match="at least 2 points"):
        stats.energy_distance_test(x[:1], y)


def _visible(n, start_in, found_at):
    """(n, 11) visibility: in view from the start where start_in, else from step found_at[k] (None: never)."""
    v = np.zeros((n, 11), int)
    for k in range(n):
        if start_in[k]:
            v[k] = 1
        elif found_at[k] is not None:
            v[k, found_at[k] :] = 1
    return {"visible": v.tolist()}


def test_finding_the_hand_counts_discordant_episodes():
    start_in = [True] * 10 + [False] * 12
    agent = _visible(22, start_in, [None] * 10 + [3] * 11 + [None])
    random = _visible(22, start_in, [None] * 10 + [5] + [None] * 11)
    res = bh.finding_the_hand(agent, random)
    assert res["start_out_of_view"] == 12 and res["only_agent"] == 10 and res["only_random_policy"] == 0
    assert res["end_in_view"]["agent"] == pytest.approx(11 / 12) and res["end_in_view"]["random_policy"] == pytest.approx(1 / 12)
    assert res["p"] == pytest.approx(2 * 0.5**10) and res["holds"]
    assert res["steps_to_view"]["agent"] == {"found": 11, "mean_steps": 3.0}
    assert not bh.finding_the_hand(random, agent)["holds"]  # the direction matters
    with pytest.raises(ValueError, match="not paired"):
        bh.finding_the_hand(agent, _visible(22, [True] * 22, [None] * 22))
    assert "no episode" in bh.finding_the_hand(_visible(3, [True] * 3, [None] * 3), _visible(3, [True] * 3, [None] * 3))["reason"]


def test_sidestepping_counts_episodes_that_start_behind_the_board_and_end_with_the_target_seen():
    """Figure 9 as a test: of the episodes whose target starts behind the board, those that end
    with it seen (in view and not behind the board); in view but still behind does not count."""
    n = 14
    in_view = _visible(n, [True] * n, [None] * n)  # inside the image throughout
    behind = np.zeros((n, 11), int)
    behind[:10, :] = 1  # episodes 0-9 start behind the board
    agent_behind, random_behind = behind.copy(), behind.copy()
    agent_behind[:9, 4:] = 0  # the agent clears the line of sight in 9 of them, from step 4
    random_behind[9, 6:] = 0  # the random policy in one other
    agent = {**in_view, "occluded": agent_behind.tolist()}
    random = {**in_view, "occluded": random_behind.tolist()}
    res = bh.sidestepping(agent, random)
    assert res["start_behind_board"] == 10 and res["only_agent"] == 9 and res["only_random_policy"] == 1
    assert res["end_seen"] == {"agent": pytest.approx(0.9), "random_policy": pytest.approx(0.1)}
    assert res["p"] == pytest.approx(stats.mcnemar_exact(9, 1)) and res["holds"]
    assert res["steps_to_seen"]["agent"] == {"found": 9, "mean_steps": 4.0}
    assert not bh.sidestepping(random, agent)["holds"]
    out_of_image = {"visible": np.zeros((n, 11), int).tolist(), "occluded": agent_behind.tolist()}
    assert bh.sidestepping(out_of_image, random)["end_seen"]["agent"] == 0.0  # clear of the board, not in view
    with pytest.raises(ValueError, match="not paired"):
        bh.sidestepping(agent, {**in_view, "occluded": np.zeros((n, 11), int).tolist()})
    clear = {**in_view, "occluded": np.zeros((n, 11), int).tolist()}
    assert "no episode" in bh.sidestepping(clear, clear)["reason"]


def test_board_detour_finds_paths_that_part_where_the_board_blocks_the_view():
    """Figure 9's pair: the same episodes with the board and with it hidden. Where the target
    starts behind the board the paths end 0.3 m apart, elsewhere 0.01 m: the board moves the
    path where it blocks; the path with it is the longer (a detour), by known amounts."""
    n, steps = 12, 5
    start = np.array([True] * 5 + [False] * 7)
    hidden = np.zeros((n, steps + 1, 3))
    hidden[:, :, 0] = np.linspace(0.0, 0.4, steps + 1)  # a straight 0.4 m path
    board = hidden.copy()
    board[start, 1:, 1] = 0.3  # a step sideways of 0.3 m at the first move, then parallel
    board[~start, -1, 2] = 0.01
    occluded = np.zeros((n, steps + 1), int)
    occluded[start, 0] = 1
    visible = np.ones((n, steps + 1), int)
    common = {"hand_digest": list(range(n)), "visible": visible.tolist()}
    with_board = {**common, "trajectories": board.tolist(), "occluded": occluded.tolist(), "end_L": [2.0] * n}
    no_board = {**common, "trajectories": hidden.tolist(), "occluded": np.zeros_like(occluded).tolist(), "end_L": [1.5] * n}
    res = bh.board_detour(with_board, no_board)
    assert res["start_behind_board"] == 5 and res["holds"]
    assert res["end_separation_m"]["start_behind"] == pytest.approx(0.3) and res["end_separation_m"]["others"] == pytest.approx(0.01)
    step = math.hypot(0.08, 0.3)  # the first move with the board
    assert res["path_length_m"]["board"] == pytest.approx(step + 0.32) and res["path_length_m"]["hidden"] == pytest.approx(0.4)
    assert res["end_L"] == {"board": 2.0, "hidden": 1.5} and res["end_seen"] == {"board": 1.0, "hidden": 1.0}
    assert not bh.board_detour(no_board | {"occluded": occluded.tolist()}, no_board)["holds"]  # the same paths: no detour
    with pytest.raises(ValueError, match="not paired"):
        bh.board_detour(with_board, {**no_board, "hand_digest": [0] * n})
    with pytest.raises(ValueError, match="hide-occluder"):
        bh.board_detour(with_board, with_board)
    assert "fewer than 2" in bh.board_detour({**with_board, "occluded": np.zeros_like(occluded).tolist()}, no_board)["reason"]


def _ends(uv, visible=None):
    uv = np.asarray(uv, float)
    vis = np.ones(len(uv), bool) if visible is None else np.asarray(visible)
    return {"end_uv": uv[:, None, :].tolist(), "end_visible": vis[:, None].tolist()}


def test_framing_finds_a_tight_behavioural_fovea_and_its_distance_from_the_fovea():
    rng = np.random.default_rng(1)
    tight = _ends(rng.normal([0.3, 0.0], 0.03, (40, 2)))
    loose = _ends(rng.uniform(-1, 1, (40, 2)), visible=[True] * 30 + [False] * 10)
    res = bh.framing(tight, loose, fovea_u=0.3)
    assert res["in_view"] == {"agent": 40, "random_policy": 30, "episodes": 40}
    assert res["holds"] and res["spread"]["p"] < 1e-6
    assert res["box95"]["agent"]["u"][0] > 0.2 and res["box95"]["agent"]["u"][1] < 0.4
    assert res["from_fovea"]["agent"] < 0.1 < res["from_fovea"]["random_policy"] and res["from_fovea"]["p"] < 1e-6
    assert not bh.framing(loose, tight)["holds"]
    assert "fewer than 3" in bh.framing(_ends([[0, 0]] * 5, [False] * 5), loose)["reason"]


def test_fovea_pull_needs_the_offsets_direction():
    rng = np.random.default_rng(2)
    left, right = _ends(rng.normal([-0.4, 0], 0.1, (20, 2))), _ends(rng.normal([0.4, 0], 0.1, (20, 2)))
    res = bh.fovea_pull(left, right, -0.5, 0.5)
    assert res["holds"] and res["diff"] == pytest.approx(0.8, abs=0.1) and res["p"] < 1e-6
    # each run frames about 0.1 from its own fovea ((+-0.4, 0) against (+-0.5, 0), spread 0.1)
    assert res["from_fovea"][0] == pytest.approx(res["from_fovea"][1], abs=0.05) and 0.08 < res["from_fovea"][0] < 0.25
    assert not bh.fovea_pull(right, left, -0.5, 0.5)["holds"]
    with pytest.raises(ValueError, match="must be below"):
        bh.fovea_pull(left, right, 0.5, -0.5)


def test_viewpoints_and_swapped_target():
    rng = np.random.default_rng(3)
    side = {"end_camera_pos": rng.normal([0.5, 0, 0.1], 0.02, (24, 3)).tolist()}
    above = {"end_camera_pos": rng.normal([0.1, 0, 0.5], 0.02, (24, 3)).tolist()}
    assert bh.viewpoints(side, above, permutations=300)["holds"]
    assert not bh.viewpoints(side, {"end_camera_pos": rng.normal([0.5, 0, 0.1], 0.02, (24, 3)).tolist()}, permutations=300)["holds"]
    # One corner for both targets, half the episodes 0.1 mm off: significant, and the same place.
    corner = [[1.215, 0.264, 0.786]] * 24
    nudged = corner[:12] + [[1.215, 0.2641, 0.786]] * 12
    res = bh.viewpoints({"end_camera_pos": corner}, {"end_camera_pos": nudged}, permutations=300)
    assert res["p"] < 0.05 and not res["holds"]
    own = {"end_L": (3.0 + rng.normal(0, 0.1, 24)).tolist()}
    worse = {"end_L": (np.array(own["end_L"]) + 0.3 + rng.normal(0, 0.05, 24)).tolist()}
    res = bh.swapped_target(own, worse)
    assert res["holds"] and res["test"]["mean_diff"] == pytest.approx(0.3, abs=0.05)
    assert not bh.swapped_target(worse, own)["holds"]


def test_run_behaviours_reports_what_old_records_cannot_show():
    rng = np.random.default_rng(4)

    def rec(centre):
        return {
            **_ends(rng.normal(centre, 0.05, (10, 2))),
            **_visible(10, [False] * 10, [2] * 10),
            "end_camera_pos": rng.normal(size=(10, 3)).tolist(),
            "end_L": rng.normal(3, 0.1, 10).tolist(),
        }

    targets = ("wrist_flexion", "wrist_deviation")
    results = {role: {"per_target": {t: rec([0, 0]) for t in targets}} for role in ("agent", "random_policy", "swapped")}
    del results["random_policy"]["per_target"]["wrist_flexion"]["visible"]  # made before per-step visibility
    out = bh.run_behaviours(results)
    flex = out["per_target"]["wrist_flexion"]
    assert not flex["finding_the_hand"]["holds"] and "'visible'" in flex["finding_the_hand"]["reason"]
    assert "p" in out["per_target"]["wrist_deviation"]["finding_the_hand"] and "swapped_target" in flex
    assert list(out["viewpoints"]) == ["wrist_flexion vs wrist_deviation"]
    text = "\n".join(behaviours_markdown(out, "Behaviours"))
    assert "| wrist_flexion |" in text and "Viewpoints, wrist_flexion vs wrist_deviation" in text
    assert "sidestepping" not in flex and "Sidestepping" not in text  # no board in the run
    results["agent"]["config"] = {"env": {"occluder": True}}
    boarded = bh.run_behaviours(results)["per_target"]["wrist_deviation"]["sidestepping"]
    assert not boarded["holds"] and "'occluded'" in boarded["reason"]  # evaluated before the board was tested
    assert "Sidestepping the board, wrist_deviation" in "\n".join(behaviours_markdown(bh.run_behaviours(results), "B"))
    assert "board_detour" not in bh.run_behaviours(results)["per_target"]["wrist_deviation"]  # no hidden-board evaluation
    results["hidden"] = results["swapped"]
    detour = bh.run_behaviours(results)["per_target"]["wrist_deviation"]["board_detour"]
    assert not detour["holds"] and "'hand_digest'" in detour["reason"]
    assert "The board moves the path, wrist_deviation" in "\n".join(behaviours_markdown(bh.run_behaviours(results), "B"))


def test_run_behaviours_keeps_its_inputs_recomputes_from_them_and_refuses_other_episodes():
    """A behaviours file is checkable: run on its own ``inputs`` it gives the same tests; and
    a random-policy evaluation of other episodes (a hand digest differs) is refused."""
    import json

    rng = np.random.default_rng(5)

    def rec(centre, spread):
        return {
            **_ends(rng.normal(centre, spread, (12, 2))),
            **_visible(12, [bool(i % 2) for i in range(12)], [3] * 12),
            "end_camera_pos": rng.normal(size=(12, 3)).tolist(),
            "end_L": rng.normal(3, 0.1, 12).tolist(),
            "hand_digest": [float(i) for i in range(12)],
            "trajectories": [[[0.0, 0.0, 0.0]]] * 12,  # not an input of any test: not kept
        }

    targets = ("wrist_flexion", "wrist_deviation")
    results = {"agent": {"per_target": {t: rec([0, 0], 0.02) for t in targets}}, "random_policy": {"per_target": {t: rec([0, 0], 0.3) for t in targets}}}
    out = json.loads(json.dumps(bh.run_behaviours(results)))
    assert set(out["inputs"]) == {"agent", "random_policy"} and "trajectories" not in out["inputs"]["agent"]["wrist_flexion"]
    again = json.loads(json.dumps(bh.run_behaviours({role: {"per_target": recs} for role, recs in out["inputs"].items()})))
    assert again == out
    results["random_policy"]["per_target"]["wrist_deviation"]["hand_digest"][3] += 0.001
    with pytest.raises(ValueError, match="random_policy and agent, wrist_deviation: not the same episodes"):
        bh.run_behaviours(results)


class _EchoAgent(torch.nn.Module):
    """Acts with the first four entries of the one-hot it is told (to see which it got)."""

    def __init__(self) -> None:
        super().__init__()
        self.w = torch.nn.Parameter(torch.zeros(1))

    def act(self, x: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return target[:, :4] + self.w


def test_swapped_policy_tells_the_next_targets_one_hot():
    from looking.training.actor import Actor, BatchedActor

    obs = {"image": np.zeros((1, 4, 4, 3), np.uint8), "target": np.array([0, 1, 0, 0, 0], np.float32)}
    for policy, expected in (("agent", [0, 1, 0, 0]), ("swapped", [0, 0, 1, 0])):
        actor = Actor(_EchoAgent(), 5, 0.0, np.random.default_rng(0), policy=policy)
        actor.begin_episode(obs)
        assert actor.act(obs, explore=False).tolist() == expected
    last = {"image": obs["image"], "target": np.array([0, 0, 0, 0, 1], np.float32)}  # wraps round to the first
    actor = Actor(_EchoAgent(), 5, 0.0, np.random.default_rng(0), policy="swapped")
    actor.begin_episode(last)
    assert actor.act(last, explore=False).tolist() == [1, 0, 0, 0]
    batched = BatchedActor(_EchoAgent(), 0.0, torch.Generator().manual_seed(0), policy="swapped")
    vec = {"image": obs["image"][None], "target": obs["target"][None]}
    batched.begin_episode(vec)
    assert batched.act(vec, explore=False).tolist() == [[0, 0, 1, 0]]
    with pytest.raises(ValueError, match="'swapped'"):
        Actor(_EchoAgent(), 5, 0.0, np.random.default_rng(0), policy="other")
