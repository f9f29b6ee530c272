"""The still-camera rows of one hand: each row trained in the group is the row trained alone, bit for bit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from looking.config import AgentConfig, CameraConfig, EnvConfig, PredictorConfig, ReplayConfig, RunConfig
from looking.errors import ConfigError
from looking.evaluation.baselines import BLIND_POSE, ORACLE_POSES
from looking.evaluation.still_rows import StillRow, collect_still_rows, train_still_rows

ROWS = [
    StillRow("blind", BLIND_POSE),
    StillRow("oracle-0", ORACLE_POSES[0]),
    StillRow("random"),
    StillRow("geometric", look_at_hand=True),
]


def _cfg() -> RunConfig:
    return RunConfig(
        env=EnvConfig(camera=CameraConfig(kind="foveal", resolution=16), target_sensors=("wrist_flexion", "thumb_root"), episode_seconds=1.0),
        predictor=PredictorConfig(torso_channels=(4,), mlp=(16,)),
        agent=AgentConfig(n_step=1, torso_channels=(4,), policy_mlp=(8,), critic_mlp=(8,)),
        replay=ReplayConfig(capacity=1000, batch_size=8, min_size=10),
        checkpoint_every_s=3600.0,
    )


def _arrays(path):
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def test_every_row_in_the_group_is_the_row_trained_alone(tmp_path):
    """The group's collection of each row equals that row's own predictor job's, array for
    array (frames, sensors, actions, targets, the sampler's state), and so does the fitted
    predictor, weight for weight: fixed poses, the reset draw and the servoed yaw alike."""
    from looking.evaluation.predictor_only import train_predictor_only

    cfg, episodes, updates, seed = _cfg(), 3, 6, 4
    group = train_still_rows(cfg, ROWS, episodes, updates, seed, tmp_path / "group")
    for row in ROWS:
        alone_dir = tmp_path / f"alone-{row.name}"
        alone = train_predictor_only(row.config(cfg), episodes, updates, seed=seed, state_dir=alone_dir)
        a, b = _arrays(alone_dir / "replay.npz"), _arrays(tmp_path / "group" / row.name / "replay.npz")
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=f"{row.name}: {key}")
        for (name, p), q in zip(alone.predictor.state_dict().items(), group[row.name].predictor.state_dict().values()):
            assert torch.equal(p, q), (row.name, name)
    frames = {row.name: _arrays(tmp_path / "group" / row.name / "replay.npz")["frames"] for row in ROWS}
    assert not np.array_equal(frames["blind"], frames["oracle-0"])  # the rows do see different views
    sensors = [_arrays(tmp_path / "group" / row.name / "replay.npz")["sensors"] for row in ROWS]
    assert all(np.array_equal(sensors[0], s) for s in sensors[1:])  # of the same hand


# a probe's row whose episodes take a list's poses in turn (experiments/moving_camera_cost.py --spread-from poses)
TURNS = StillRow("turns", poses=(tuple(ORACLE_POSES[0]), tuple(BLIND_POSE)))


def test_a_row_of_poses_in_turn_sees_each_pose_as_that_pose_s_row(tmp_path):
    """Episode k of a list row is the row of the list's pose k % len, frame for frame: the
    episodes of one hand, the views of the poses taken in turn."""
    cfg, rows = dataclasses.replace(_cfg(), seed=2), [*ROWS[:2], TURNS]
    arrays = {name: _arrays(path) for name, path in collect_still_rows(cfg, rows, 3, tmp_path / "rows").items()}
    frames, per = arrays["turns"]["frames"], len(arrays["turns"]["frames"]) // 3
    for k, pose_row in enumerate(("oracle-0", "blind", "oracle-0")):
        episode = slice(k * per, (k + 1) * per)
        np.testing.assert_array_equal(frames[episode], arrays[pose_row]["frames"][episode], err_msg=f"episode {k}")
    np.testing.assert_array_equal(arrays["turns"]["sensors"], arrays["blind"]["sensors"])
    with pytest.raises(ConfigError, match="poses gives each episode its pose"):
        StillRow("both", pose=BLIND_POSE, poses=(tuple(BLIND_POSE),))
    with pytest.raises(ConfigError, match=r"\(azimuth, elevation, distance, yaw\)"):
        StillRow("short", poses=((0.0, 1.0),))


def test_an_interrupted_collection_continues_to_the_same_replays(tmp_path, monkeypatch):
    """Ctrl-C during the collection saves it; the same call continues it to the replays of
    an uninterrupted one (a list row at the pose its next episode takes)."""
    import looking.evaluation.still_rows as still_rows

    cfg, rows = dataclasses.replace(_cfg(), seed=2), [*ROWS[:2], TURNS]
    whole = collect_still_rows(cfg, rows, 4, tmp_path / "whole")
    calls = {"n": 0}
    real = still_rows.RowViews.render

    def interrupting(self):
        calls["n"] += 1
        if calls["n"] == 10:  # in the second episode (an episode is 6 renders): the list row's second pose
            raise KeyboardInterrupt
        return real(self)

    monkeypatch.setattr(still_rows.RowViews, "render", interrupting)
    with pytest.raises(KeyboardInterrupt, match="run the same command again"):
        collect_still_rows(cfg, rows, 4, tmp_path / "split", checkpoint_every_s=0.0)
    assert (tmp_path / "split" / "collect" / "state.json").exists()
    monkeypatch.setattr(still_rows.RowViews, "render", real)
    split = collect_still_rows(cfg, rows, 4, tmp_path / "split")
    for row in rows:
        a, b = _arrays(whole[row.name]), _arrays(split[row.name])
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=f"{row.name}: {key}")
    assert not (tmp_path / "split" / "collect").exists()


def test_bad_rows_get_clear_errors(tmp_path):
    with pytest.raises(ConfigError, match="look_at_hand takes its position"):
        StillRow("g", pose=BLIND_POSE, look_at_hand=True)
    with pytest.raises(ConfigError, match="not a directory name"):
        StillRow("a/b")
    with pytest.raises(ConfigError, match="distinct names"):
        collect_still_rows(_cfg(), [StillRow("x"), StillRow("x", BLIND_POSE)], 1, tmp_path / "rows")
    assert not (tmp_path / "rows").exists()
