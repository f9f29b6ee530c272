"""The Blind calibration: the TD fixed point of a predictor that sees nothing, against known values and the paper."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from looking.config import EnvConfig
from looking.evaluation.calibration import PAPER_BLIND_C, blind_fixed_point, calibrate_blind
from looking.losses import categorical_l2_project, sensor_supports

GAMMA = 0.25
K = 11


def test_constant_sensor_on_an_atom_has_zero_error():
    # s = s_max always: the return is s_max / (1 - gamma), the top atom; the prior is a point mass there.
    readings = np.full((4, 10, 1), 2.0)
    fp = blind_fixed_point(readings, np.array([[0.0, 2.0]]), GAMMA, K)[0]
    assert fp["end_L"] == pytest.approx(0.0, abs=1e-6) and fp["prior_entropy"] == pytest.approx(0.0, abs=1e-6)


def test_fixed_point_is_the_mean_of_its_own_targets_and_L_bounds_KL():
    rng = np.random.default_rng(0)
    readings = np.where(rng.uniform(size=(50, 20, 1)) < 0.2, rng.uniform(0, 1, (50, 20, 1)), 0.0)
    bounds = np.array([[0.0, 1.0]])
    fp = blind_fixed_point(readings, bounds, GAMMA, K)[0]
    assert 0.0 <= fp["end_KL"] <= fp["end_L"] <= math.log(K)
    assert fp["nonzero_fraction"] == pytest.approx(float((readings[:, 1:] > 0).mean()))  # of the s_{j+1} a prediction targets
    # At the fixed point the prior's entropy equals the mean CE (Gibbs: CE(mean target, Z) = H(Z) when Z = mean target).
    assert fp["mean_L"] == pytest.approx(fp["prior_entropy"], rel=1e-6)
    # Rebuild the fixed point by hand and check it is one: Z = E[proj(s + gamma Z)].
    atoms = sensor_supports(torch.tensor(bounds), GAMMA, K)[0]
    s = torch.tensor(readings[:, 1:, 0].reshape(-1))
    probs = torch.full((K,), 1.0 / K, dtype=torch.float64)
    for _ in range(200):
        probs = categorical_l2_project(s[:, None] + GAMMA * atoms, probs.expand(len(s), -1), atoms).mean(0)
    ce = -(categorical_l2_project(s[:, None] + GAMMA * atoms, probs.expand(len(s), -1), atoms) * probs.log()).sum(-1).mean()
    assert fp["mean_L"] == pytest.approx(float(ce), rel=1e-6)


@pytest.mark.timeout(300)
def test_joint_targets_within_ten_percent_of_the_papers_blind_row():
    joints = ("forefinger_root", "thumb_root", "wrist_flexion", "wrist_deviation")
    result = calibrate_blind(EnvConfig(target_sensors=joints), episodes=30, seed=1)
    for name in joints:
        row = result["sensors"][name]
        assert row["paper_end_L"] == PAPER_BLIND_C[name]
        assert 0.9 <= row["ratio_to_paper"] <= 1.1, (name, row)
        assert row["end_KL"] == pytest.approx(math.log(1 / result["gamma_pred"]), abs=0.15)  # the KL of a prior-level predictor


def test_calibrate_command(capsys):
    from looking.cli import main

    main(["calibrate", "--episodes", "2", "--env.target-sensors", "wrist_flexion", "little_finger_touch", "--env.episode-seconds", "2"])
    out = capsys.readouterr().out
    assert "| wrist_flexion |" in out and "| little_finger_touch |" in out and "paper Blind (c)" in out
