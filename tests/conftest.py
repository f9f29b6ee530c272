"""Suite-wide settings.

The suite runs on pytest-xdist workers (``-n auto --dist loadgroup``, pyproject.toml). On a
machine with as many workers as cores, each worker gets one torch thread, and so do the
commands the tests start as subprocesses: two workers' OpenMP pools spinning on each other's
cores would run both at a fraction of their speed. Tests that start Ray share the group
``ray`` (one worker, one at a time), because they check that a run leaves no Ray process
behind by counting the machine's Ray processes before and after.
"""

from __future__ import annotations

import os

if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ["OMP_NUM_THREADS"] = "1"  # inherited by subprocesses
    import torch

    torch.set_num_threads(1)
