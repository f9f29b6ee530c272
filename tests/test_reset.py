"""The reset curriculum: its schedule, the resets it draws, and a training run that widens."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from looking.config import FRONTAL_RESET_RANGES, CurriculumConfig, EnvConfig, RunConfig, config_to_dict, run_config_from_dict
from looking.env.gym import LookAtEnv
from looking.env.reset import reset_options, reset_ranges, widening
from looking.presets import PRESETS


def _approx(ranges):
    return pytest.approx(np.asarray(ranges, float).ravel().tolist())


def _flat(ranges):
    return np.asarray(ranges, float).ravel().tolist()


def test_widening_is_linear_between_its_updates_and_off_by_default():
    cur = CurriculumConfig(widen_from_updates=100, widen_until_updates=300)
    assert [widening(cur, v) for v in (0, 100, 150, 300, 10**6)] == [0.0, 0.0, 0.25, 1.0, 1.0]
    cfg = RunConfig(curriculum=cur)
    assert _flat(reset_ranges(cfg, 0)) == _approx(FRONTAL_RESET_RANGES)
    assert _flat(reset_ranges(cfg, 300)) == _approx(cfg.env.cambot_reset_ranges)
    mid = reset_ranges(cfg, 200)  # every bound halfway
    for m, s, e in zip(mid, FRONTAL_RESET_RANGES, cfg.env.cambot_reset_ranges):
        assert m == pytest.approx(((s[0] + e[0]) / 2, (s[1] + e[1]) / 2))
    off = RunConfig()
    assert not off.curriculum.enabled and widening(off.curriculum, 0) == 1.0
    assert reset_options(off, 0, {"target_index": 1}) == {"target_index": 1}
    assert reset_options(cfg, 0, {"target_index": 1})["target_index"] == 1
    assert not PRESETS["paper"].curriculum.enabled
    paper_world = PRESETS["cpu-paper"]  # the paper's environment exactly, reached by the curriculum
    assert paper_world.env == EnvConfig() and paper_world.curriculum.enabled
    assert paper_world.agent.relabel_targets and not PRESETS["paper"].agent.relabel_targets  # on in cpu-paper only, not the paper's
    assert run_config_from_dict(config_to_dict(cfg)).curriculum == cur  # saved and read back with the run


def test_bad_curricula_are_refused():
    with pytest.raises(ValueError, match="widen_until_updates=100 must exceed"):
        CurriculumConfig(widen_from_updates=100, widen_until_updates=100)
    with pytest.raises(ValueError, match="widen_from_updates=-1"):
        CurriculumConfig(widen_from_updates=-1)
    with pytest.raises(ValueError, match="CurriculumConfig.start_distance="):
        CurriculumConfig(start_distance=(0.1, 0.5))
    with pytest.raises(ValueError, match="not implemented for backend='warp'"):
        RunConfig(backend="warp", curriculum=CurriculumConfig(widen_until_updates=10))


def test_reset_ranges_option_moves_only_the_camera_start():
    env = LookAtEnv(EnvConfig(target_sensors=("wrist_flexion",)))
    narrow = ((0.1, 0.2), (0.5, 0.6), (0.3, 0.4), (0.0, 0.0))
    try:
        for seed in range(10):
            _, wide = env.reset(seed=seed)
            _, inside = env.reset(seed=seed, options={"reset_ranges": narrow})
            q = inside["cambot_qpos"]
            assert all(lo - 1e-3 <= q[j] <= hi + 1e-3 for j, (lo, hi) in enumerate(narrow)), q
            np.testing.assert_array_equal(wide["sensors"], inside["sensors"])  # the same draws: the same hand
        with pytest.raises(ValueError, match="4 \\(min, max\\) ranges"):
            env.reset(seed=0, options={"reset_ranges": narrow[:3]})
    finally:
        env.close()


def test_a_training_run_widens_its_resets(tmp_path, monkeypatch):
    from looking.training import train
    from looking.training.logger import read_metrics

    seen = []
    real_reset = LookAtEnv.reset

    def spy(self, *, seed=None, options=None):
        if options and "reset_ranges" in options:
            seen.append(options["reset_ranges"])
        return real_reset(self, seed=seed, options=options)

    monkeypatch.setattr(LookAtEnv, "reset", spy)
    cfg = dataclasses.replace(
        PRESETS["smoke"], total_env_steps=400, curriculum=CurriculumConfig(widen_from_updates=0, widen_until_updates=60)
    )
    train(cfg, tmp_path / "run", progress=False)
    assert _flat(seen[0]) == _approx(FRONTAL_RESET_RANGES)  # the first episodes: untrained policy, the start ranges
    assert _flat(seen[-1]) == _approx(cfg.env.cambot_reset_ranges)  # widened to the env's by update 60
    w = [r["widening"] for r in read_metrics(tmp_path / "run") if r.get("kind") == "episode"]
    assert w[0] == 0.0 and w[-1] == 1.0 and all(a <= b for a, b in zip(w, w[1:]))
    assert math.isclose(len(w), 400 / cfg.env.steps_per_episode)
