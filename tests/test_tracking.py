"""Tracking (analysis/tracking.py): known values on made-up tracks, the paired test's refusals,
and the records an evaluation keeps for it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from looking.analysis.tracking import run_tracking, tracking, tracking_figure, tracking_markdown
from looking.errors import InputError
from looking.presets import PRESETS

T, EPISODES = 20, 8


def _records(kind: str, seed: int = 0) -> dict:
    """Made-up evaluation records: the target's own motion is a random walk; ``follow`` cancels
    it (the target stays at (0.2, -0.1)), ``still`` lets it move the image, ``lost`` never sees it."""
    rng = np.random.default_rng(seed)
    rec: dict = {"uv_track": [], "own_motion": [], "visible": [], "hand_digest": []}
    for k in range(EPISODES):
        own = rng.normal(0, 0.05, (T, 2))
        if kind == "follow":
            uv = np.tile([0.2, -0.1], (T + 1, 1)) + rng.normal(0, 0.005, (T + 1, 2))
        else:
            uv = np.vstack([[0.0, 0.0], np.cumsum(own, axis=0)])
        rec["uv_track"].append(uv.tolist())
        rec["own_motion"].append(own.tolist())
        rec["visible"].append([0 if kind == "lost" else 1] * (T + 1))
        rec["hand_digest"].append(float(k))
    return rec


def test_a_camera_that_cancels_the_targets_motion_follows_and_frames_it_tighter():
    t = tracking(_records("follow"), _records("still"))
    assert t["follow_gain"]["agent"] == pytest.approx(1.0, abs=0.1)
    assert t["follow_gain"]["random_policy"] == pytest.approx(0.0, abs=1e-9)  # image motion is own motion
    assert t["framing_point"]["agent"] == pytest.approx([0.2, -0.1], abs=0.01)
    assert t["framing_error"]["agent"] < t["framing_error"]["random_policy"]
    assert t["holds"] and t["follows"]
    # The still camera's error grows with the target's speed; the follower's does not.
    slopes = t["error_by_own_speed"]
    assert abs(slopes["agent"]["slope"]) < 0.2 and len(slopes["agent"]["bins"]) == 3


def test_the_same_policy_on_both_sides_shows_no_effect():
    t = tracking(_records("still", 1), _records("still", 1))
    assert t["framing_error"]["test"]["mean_diff"] == 0 and not t["holds"] and not t["follows"]


def test_a_target_never_in_view_is_reported_not_tested():
    t = tracking(_records("lost"), _records("still"))
    assert not t["holds"] and "reason" in t["framing_error"]["test"] and t["framing_error"]["agent"] is None


def test_other_episodes_are_refused_and_old_records_are_named():
    other = _records("still")
    other["hand_digest"][3] = 99.0
    with pytest.raises(InputError, match="episodes differ"):
        tracking(_records("follow"), other)
    old = {k: v for k, v in _records("still").items() if k != "own_motion"}
    assert "own_motion" in tracking(_records("follow"), old)["reason"]


def test_run_tracking_keeps_its_inputs_and_renders(tmp_path):
    results = {"agent": {"per_target": {"a": _records("follow")}}, "random_policy": {"per_target": {"a": _records("still")}}}
    out = run_tracking(results)
    again = run_tracking({role: {"per_target": recs} for role, recs in out["inputs"].items()})
    assert again["per_target"] == out["per_target"]
    assert "| a |" in "\n".join(tracking_markdown(out, "Tracking"))
    path = tracking_figure(results["agent"]["per_target"]["a"], results["random_policy"]["per_target"]["a"], tmp_path / "f.png", "t")
    assert path.stat().st_size > 5_000


def test_an_evaluation_records_the_track_and_a_still_cameras_image_motion_is_the_targets_own():
    from looking.evaluation.rollouts import evaluate_learner
    from looking.learner import Learner

    cfg = dataclasses.replace(PRESETS["smoke"], env=PRESETS["smoke"].env.replace(episode_seconds=1.0, camera_pose=(0.3, 0.5, 0.4, 0.0)))
    learner = Learner(cfg, np.array([[-1.0, 1.0]] * len(cfg.env.target_sensors)))
    result = evaluate_learner(cfg, learner, "zero", 2, seed=3, targets=("wrist_flexion",))
    rec = result["per_target"]["wrist_flexion"]
    uv, own = np.asarray(rec["uv_track"][0]), np.asarray(rec["own_motion"][0])
    assert uv.shape == (cfg.env.steps_per_episode + 1, 2) and own.shape == (cfg.env.steps_per_episode, 2)
    assert np.abs(own).max() > 1e-3  # the wrist moves
    np.testing.assert_allclose(np.diff(uv, axis=0), own, atol=2e-4)  # 4-decimal rounding


def test_a_target_that_hardly_moves_by_itself_has_no_follow_gain():
    """The hand's wrist joints sit on its fixed forearm: their own image motion is about zero,
    and a gain (a ratio over that motion) would be noise. Below MIN_OWN_MOTION it is not
    measured, and the report says why; the framing test stands."""
    from looking.analysis.tracking import MIN_OWN_MOTION

    def nearly_still(kind):
        rec = _records(kind)
        rec["own_motion"] = (np.asarray(rec["own_motion"]) * (0.5 * MIN_OWN_MOTION / 0.05)).tolist()
        return rec

    t = tracking(nearly_still("follow"), nearly_still("still"))
    assert t["follow_gain"]["agent"] is None and "moving by itself" in t["follow_gain"]["test"]["reason"] and not t["follows"]
    assert t["holds"]  # the follower's track sits at one point; the still camera's wanders
    lines = "\n".join(tracking_markdown({"per_target": {"wrist": t}}, "Tracking"))
    assert "- wrist: follow gain not tested: fewer than 3 episodes" in lines
