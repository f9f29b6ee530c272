"""D4PG (looking.d4pg) learns: the camera agent's learner solves the pixel toy problem (slow; CI runs it)."""

from __future__ import annotations

import pytest
import torch

from looking.bench.toy import run_toy


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_d4pg_solves_the_toy_problem():
    torch.set_num_threads(1)
    result = run_toy(n_step=1, updates=600, seed=0)  # final error 0.020 at 600 (0.024 at 1,000), a random policy 0.67
    assert result["random_error"] > 0.4  # the problem is not trivial
    assert result["final_error"] < 0.15, result
