"""The behaviours of the paper's section 4, each as a test on evaluation records.

Every function takes the per-target records of :func:`looking.evaluation.rollouts.evaluate_policy`
(``result["per_target"][name]``) and returns a JSON-ready dict with the numbers, the test's
statistic and p-value, and ``holds``: whether the behaviour is seen at ``alpha`` in the
direction the paper claims. Records of two policies on the same evaluation seed play the
same episodes, so tests between policies of one run are paired where the quantity is per
episode; quantities of a distribution (a spread, a set of positions) get two-sample tests.

* :func:`finding_the_hand` (4.1: the hand starts out of view about half the time): of the
  episodes whose target starts outside the widest scale, the fraction that end with it
  inside, agent against the random-action policy, by McNemar's exact test on the same
  episodes; and the mean number of steps until it first comes into view.
* :func:`sidestepping` (4.7, figure 9, runs with the occluding board): of the episodes whose
  target starts behind the board, the fraction that end with it seen (inside the widest scale
  and not behind the board), agent against the random-action policy (McNemar's exact test),
  and the mean steps until it is first seen.
* :func:`board_detour` (4.7, figure 9's pair): one policy on the same episodes with the
  board and with it hidden; the paths end further apart where the board blocks the view.
* :func:`framing` (4.4, figure 6b/c, the behavioural fovea): the paper's 95 % box of the
  target's end position in the image, and each episode's distance from the policy's median
  end position, agent against random-action policy (Mann-Whitney U, one-sided: the agent's
  is tighter). With a foveal camera also the distance from the physical fovea.
* :func:`fovea_pull` (4.5, figure 7): the mean end u of two runs whose fovea is offset to
  either side differs in the offset's direction (Welch's t-test).
* :func:`viewpoints` (4.6, figure 8): the end camera positions of two targets differ, by an
  energy-distance permutation test.
* :func:`swapped_target` (4.6): the policy given the episode's own one-hot against the same
  policy given another target's one-hot (``looking evaluate --policy swapped``), scored on
  the episode's true target: the own one-hot's end L is lower (paired t-test).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from looking.analysis.stats import energy_distance_test, mcnemar_exact, paired_t, same_episodes
from looking.errors import ConfigError, InputError

#: Steps counted as "the episode's end" when asking where the target is framed: the last one.
END = -1


def _shown(test: Any, *args: Any, **kwargs: Any) -> dict[str, Any]:
    """``test(*args, **kwargs)``, or why the records cannot show it: an evaluation made
    before a field was recorded (e.g. per-step ``visible``) lacks it."""
    try:
        return test(*args, **kwargs)
    except KeyError as error:
        return {"holds": False, "reason": f"the evaluation has no {error.args[0]!r}: evaluate the run again with this version"}


def finding_the_hand(agent: dict[str, Any], random: dict[str, Any], alpha: float = 0.05) -> dict[str, Any]:
    """Episodes whose target starts out of view: how many end with it in view, agent
    against the random-action policy on the same episodes (McNemar's exact test), and the
    mean steps until it first comes into view (over the episodes where it does)."""
    va, vr = _paired_flags(agent, random, "visible")
    start_out = ~va[:, 0]
    if not np.array_equal(start_out, ~vr[:, 0]):
        raise InputError("the two evaluations are not paired: the target starts in view in different episodes")
    out: dict[str, Any] = {"episodes": int(len(va)), "start_out_of_view": int(start_out.sum())}
    if not start_out.any():
        return {**out, "holds": False, "reason": "no episode starts with the target out of view"}
    test = _end_state_test(va[start_out], vr[start_out], alpha)
    return {
        **out,
        "end_in_view": test.pop("end"),
        **test,
        "steps_to_view": {"agent": _steps_to_first(va[start_out]), "random_policy": _steps_to_first(vr[start_out])},
    }


def _steps_to_first(v: np.ndarray) -> dict[str, Any]:
    """(E, T+1) flags: how many episodes ever set the flag, and the mean first step of those."""
    found = v.any(axis=1)
    return {"found": int(found.sum()), "mean_steps": float(v.argmax(axis=1)[found].mean()) if found.any() else None}


def _end_state_test(a: np.ndarray, r: np.ndarray, alpha: float) -> dict[str, Any]:
    """The flags' last step, agent ``a`` against the random policy ``r`` on the same episodes:
    their means, the discordant pairs and McNemar's exact test; ``holds`` in the agent's favour."""
    ea, er = a[:, END], r[:, END]
    b, c = int((ea & ~er).sum()), int((~ea & er).sum())  # discordant pairs
    p = mcnemar_exact(b, c)
    return {
        "end": {"agent": float(ea.mean()), "random_policy": float(er.mean())},
        "only_agent": b,
        "only_random_policy": c,
        "p": p,
        "holds": bool(b > c and p < alpha),
    }


def _paired_flags(agent: dict[str, Any], random: dict[str, Any], key: str) -> tuple[np.ndarray, np.ndarray]:
    a, r = np.asarray(agent[key], dtype=bool), np.asarray(random[key], dtype=bool)
    if a.shape != r.shape:
        raise InputError(f"the two evaluations are not paired: {key} of shape {a.shape} and {r.shape}")
    return a, r


def _seen(rec: dict[str, Any]) -> np.ndarray:
    """(E, T+1) flags: the target is seen, inside the widest scale and not behind the board."""
    return np.asarray(rec["visible"], bool) & ~np.asarray(rec["occluded"], bool)


def sidestepping(agent: dict[str, Any], random: dict[str, Any], alpha: float = 0.05) -> dict[str, Any]:
    """Figure 9's claim, as a test: of the episodes whose target starts behind the occluding
    board (the board crosses the line of sight at the first step), how many end with the
    target seen (inside the widest scale and not behind the board), agent against the
    random-action policy on the same episodes (McNemar's exact test); and the mean steps
    until it is first seen."""
    va, vr = _paired_flags(agent, random, "visible")
    oa, orr = _paired_flags(agent, random, "occluded")
    start = oa[:, 0]
    if not np.array_equal(start, orr[:, 0]):
        raise InputError("the two evaluations are not paired: the target starts behind the board in different episodes")
    out: dict[str, Any] = {"episodes": int(len(va)), "start_behind_board": int(start.sum())}
    if not start.any():
        return {**out, "holds": False, "reason": "no episode starts with the target behind the board"}
    seen_a, seen_r = _seen(agent)[start], _seen(random)[start]
    test = _end_state_test(seen_a, seen_r, alpha)
    return {
        **out,
        "end_seen": test.pop("end"),
        **test,
        "steps_to_seen": {"agent": _steps_to_first(seen_a), "random_policy": _steps_to_first(seen_r)},
    }


def board_detour(with_board: dict[str, Any], hidden: dict[str, Any], alpha: float = 0.05) -> dict[str, Any]:
    """Figure 9's pair, over many episodes: one policy on the same episodes with the board
    and with it drawn and moved away (``looking evaluate --hide-occluder`` under the same
    seed). The test: the board moves the camera's path where it blocks the view, so the two
    paths end further apart in the episodes whose target starts behind the board than in
    the others (one-sided Mann-Whitney U on the end separations, metres). Also, over the
    episodes starting behind the board: the path lengths with and without it (paired t; a
    detour makes the first longer) and the end L and end-seen fractions of both."""
    from scipy import stats

    if not np.array_equal(np.asarray(with_board["hand_digest"]), np.asarray(hidden["hand_digest"])):
        raise InputError("the two evaluations are not paired: their hands moved differently (evaluate both with one --seed)")
    if np.asarray(hidden["occluded"], bool).any():
        raise InputError("the second evaluation has a board in the way: evaluate it with --hide-occluder")
    tw, th = np.asarray(with_board["trajectories"], float), np.asarray(hidden["trajectories"], float)
    start = np.asarray(with_board["occluded"], bool)[:, 0]
    out: dict[str, Any] = {"episodes": int(len(tw)), "start_behind_board": int(start.sum())}
    if start.sum() < 2 or (~start).sum() < 2:
        return {**out, "holds": False, "reason": "fewer than 2 episodes start behind the board, or fewer than 2 do not"}
    separation = np.linalg.norm(tw[:, END] - th[:, END], axis=1)
    test = stats.mannwhitneyu(separation[start], separation[~start], alternative="greater")

    # path lengths of the episodes starting behind the board, with it and hidden
    lw, lh = (np.linalg.norm(np.diff(t[start], axis=1), axis=2).sum(axis=1) for t in (tw, th))
    seen, seen_hidden = _seen(with_board)[start, END], _seen(hidden)[start, END]
    return {
        **out,
        "end_separation_m": {"start_behind": float(separation[start].mean()), "others": float(separation[~start].mean()), "p": float(test.pvalue)},
        "path_length_m": {"board": float(lw.mean()), "hidden": float(lh.mean()), **paired_t(lw, lh)},
        "end_L": {"board": float(np.mean(np.asarray(with_board["end_L"])[start])), "hidden": float(np.mean(np.asarray(hidden["end_L"])[start]))},
        "end_seen": {"board": float(seen.mean()), "hidden": float(seen_hidden.mean())},
        "holds": bool(separation[start].mean() > separation[~start].mean() and test.pvalue < alpha),
    }


def box95(uv: np.ndarray) -> dict[str, list[float]]:
    """The paper's red box (figure 6): 2.5 % to 97.5 % of the end positions along each axis."""
    lo, hi = np.percentile(uv, [2.5, 97.5], axis=0)
    return {"u": [float(lo[0]), float(hi[0])], "v": [float(lo[1]), float(hi[1])]}


def _end_uv_in_view(rec: dict[str, Any]) -> np.ndarray:
    """(M, 2) widest-scale end positions of the episodes whose target ends in view."""
    uv = np.asarray(rec["end_uv"], float)[:, 0]
    seen = np.asarray(rec["end_visible"], bool)[:, 0]
    return uv[seen]


def framing(agent: dict[str, Any], random: dict[str, Any], fovea_u: float | None = None, alpha: float = 0.05) -> dict[str, Any]:
    """The behavioural fovea: where and how tightly each policy frames the target at the
    episode's end (widest scale, episodes ending with the target in view). The test: each
    in-view episode's distance from its policy's median end position is smaller for the
    agent (one-sided Mann-Whitney U). ``fovea_u``: the physical fovea's u (a foveal camera's
    ``fovea_offset``; v = 0): also the mean distance from it, with the same test."""
    from scipy import stats

    ua, ur = _end_uv_in_view(agent), _end_uv_in_view(random)
    out: dict[str, Any] = {
        "in_view": {"agent": int(len(ua)), "random_policy": int(len(ur)), "episodes": len(agent["end_uv"])},
    }
    if len(ua) < 3 or len(ur) < 3:
        return {**out, "holds": False, "reason": "fewer than 3 episodes end with the target in view"}

    def spread(uv: np.ndarray) -> np.ndarray:
        return np.linalg.norm(uv - np.median(uv, axis=0), axis=1)

    sa, sr = spread(ua), spread(ur)
    test = stats.mannwhitneyu(sa, sr, alternative="less")
    out.update(
        box95={"agent": box95(ua), "random_policy": box95(ur)},
        median_uv={"agent": np.median(ua, axis=0).tolist(), "random_policy": np.median(ur, axis=0).tolist()},
        spread={"agent": float(sa.mean()), "random_policy": float(sr.mean()), "p": float(test.pvalue)},
        holds=bool(sa.mean() < sr.mean() and test.pvalue < alpha),
    )
    if fovea_u is not None:
        centre = np.array([fovea_u, 0.0])
        da, dr = np.linalg.norm(ua - centre, axis=1), np.linalg.norm(ur - centre, axis=1)
        t = stats.mannwhitneyu(da, dr, alternative="less")
        out["from_fovea"] = {"fovea_u": fovea_u, "agent": float(da.mean()), "random_policy": float(dr.mean()), "p": float(t.pvalue)}
    return out


def fovea_pull(left: dict[str, Any], right: dict[str, Any], left_offset: float, right_offset: float, alpha: float = 0.05) -> dict[str, Any]:
    """Figure 7's claim for one target: two runs whose fovea sits at ``left_offset`` <
    ``right_offset`` frame the target at a larger mean end u in the second (Welch's t-test,
    two-sided, on the episodes ending with the target in view). Also each run's mean distance
    of the end position from its own physical fovea (``from_fovea``, descriptive)."""
    from scipy import stats

    if not left_offset < right_offset:
        raise ConfigError(f"left_offset {left_offset} must be below right_offset {right_offset}")
    uv_l, uv_r = _end_uv_in_view(left), _end_uv_in_view(right)
    ul, ur = uv_l[:, 0], uv_r[:, 0]
    out: dict[str, Any] = {"offsets": [left_offset, right_offset], "in_view": [int(len(ul)), int(len(ur))]}
    if len(ul) < 2 or len(ur) < 2:
        return {**out, "holds": False, "reason": "fewer than 2 episodes end with the target in view"}
    t = stats.ttest_ind(ur, ul, equal_var=False)
    diff = float(ur.mean() - ul.mean())
    p = float(t.pvalue) if math.isfinite(t.pvalue) else (0.0 if diff != 0 else 1.0)
    from_fovea = [float(np.linalg.norm(uv - [offset, 0.0], axis=1).mean()) for uv, offset in ((uv_l, left_offset), (uv_r, right_offset))]
    return {
        **out,
        "mean_u": [float(ul.mean()), float(ur.mean())],
        "diff": diff,
        "p": p,
        "from_fovea": from_fovea,
        "holds": bool(diff > 0 and p < alpha),
    }


#: The smallest energy distance (metres) counted as different viewpoints: two places 1 cm apart.
#: Policies that park the camera in one corner of its range end every episode there to the
#: stored precision (0.1 mm), so a permutation test alone calls two targets' corners
#: "different" when a few episodes differ in the fourth decimal (cpu-gripper seed 79,
#: 2026-12-24: both targets at one corner, energy distance 1e-5 m, p = 0.0005).
MIN_VIEWPOINT_ENERGY_M = 0.02


def viewpoints(a: dict[str, Any], b: dict[str, Any], alpha: float = 0.05, permutations: int = 2000) -> dict[str, Any]:
    """Figure 8's claim for two targets: their end camera positions come from different
    distributions (energy-distance permutation test, p < ``alpha``), and differ by at least
    :data:`MIN_VIEWPOINT_ENERGY_M` (for two points, an energy distance of twice the distance
    between them)."""
    pa, pb = np.asarray(a["end_camera_pos"], float), np.asarray(b["end_camera_pos"], float)
    test = energy_distance_test(pa, pb, permutations=permutations)
    return {
        "mean_pos": [pa.mean(axis=0).tolist(), pb.mean(axis=0).tolist()],
        "spread_m": [float(np.linalg.norm(pa - pa.mean(0), axis=1).mean()), float(np.linalg.norm(pb - pb.mean(0), axis=1).mean())],
        **test,
        "holds": bool(test["p"] < alpha and test["energy_distance"] >= MIN_VIEWPOINT_ENERGY_M),
    }


def swapped_target(own: dict[str, Any], swapped: dict[str, Any], alpha: float = 0.05) -> dict[str, Any]:
    """The policy told the episode's own target against the same policy told another's,
    on the same episodes and scored on the episode's own target: end L is lower with the
    own one-hot (paired t-test, two-sided)."""
    test = paired_t(swapped["end_L"], own["end_L"])  # positive: the swapped one-hot ends worse
    return {
        "end_L": {"own": float(np.mean(own["end_L"])), "swapped": float(np.mean(swapped["end_L"]))},
        "test": test,
        "holds": bool(test["mean_diff"] > 0 and test["p"] < alpha),
    }


#: The per-episode fields the behaviour tests read: :func:`run_behaviours` keeps them beside its
#: results (``inputs``), so that a reader can recompute every test from the file alone.
BEHAVIOUR_INPUTS = ("end_L", "end_uv", "end_visible", "end_camera_pos", "visible", "occluded", "hand_digest")


def run_behaviours(
    results: dict[str, dict[str, Any]], fovea_u: float | None = None, pairs: list[tuple[str, str]] | None = None, alpha: float = 0.05
) -> dict[str, Any]:
    """Every single-run behaviour of one run's evaluations: ``results`` maps a role
    (``agent``, ``random_policy`` and optionally ``swapped`` and ``hidden``) to an evaluation
    result. Per target: finding the hand and framing; sidestepping the board where the agent's
    run had one (``config.env.occluder``), and with ``hidden`` (the agent on the same episodes
    with the board hidden) whether the board moves its path; the swapped-target test where ``swapped`` is given; viewpoints for each pair of targets in ``pairs`` (default: the last two, the
    paper's wrist flexion and deviation). A behaviour the records cannot show (an old
    evaluation without per-step visibility) is reported with its reason. Every role must have
    played the agent's episodes: where the records carry hand digests they must be equal, or
    the results are refused. ``inputs`` keeps each role's :data:`BEHAVIOUR_INPUTS`."""
    agent, random = results["agent"]["per_target"], results["random_policy"]["per_target"]
    targets = list(agent)
    for role, result in results.items():
        for name in targets:
            mine, theirs = agent[name].get("hand_digest"), result["per_target"][name].get("hand_digest")
            if mine is not None and theirs is not None and not same_episodes(mine, theirs):
                raise InputError(f"{role} and agent, {name}: not the same episodes (hand digests differ); evaluate both with the same --seed")
    board = bool(results["agent"].get("config", {}).get("env", {}).get("occluder"))
    out: dict[str, Any] = {"per_target": {}, "viewpoints": {}}
    for name in targets:
        entry = {
            "finding_the_hand": _shown(finding_the_hand, agent[name], random[name], alpha),
            "framing": _shown(framing, agent[name], random[name], fovea_u, alpha),
        }
        if board:
            entry["sidestepping"] = _shown(sidestepping, agent[name], random[name], alpha)
            if "hidden" in results:
                entry["board_detour"] = _shown(board_detour, agent[name], results["hidden"]["per_target"][name], alpha)
        if "swapped" in results and len(targets) > 1:
            entry["swapped_target"] = _shown(swapped_target, agent[name], results["swapped"]["per_target"][name], alpha)
        out["per_target"][name] = entry
    for first, second in pairs if pairs is not None else ([tuple(targets[-2:])] if len(targets) > 1 else []):
        out["viewpoints"][f"{first} vs {second}"] = _shown(viewpoints, agent[first], agent[second], alpha)
    out["inputs"] = {
        role: {name: {k: rec[k] for k in BEHAVIOUR_INPUTS if k in rec} for name, rec in result["per_target"].items()}
        for role, result in results.items()
    }
    return out
