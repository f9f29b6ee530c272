"""Suite-wide settings.

The suite runs on pytest-xdist workers (``-n auto --dist loadgroup``, pyproject.toml). On a
machine with as many workers as cores, each worker gets one torch thread, and so do the
commands the tests start as subprocesses: two workers' OpenMP pools spinning on each other's
cores would run both at a fraction of their speed. Tests that start Ray share the group
``ray`` (one worker, one at a time), because they check that a run leaves no Ray process
behind by counting the machine's Ray processes before and after. The warp tests share the group
``warp``, so that warp's kernels are compiled once per suite, by one worker.

The longest units go first (:func:`pytest_collection_modifyitems`): the ``ray`` group (about
three minutes of one worker, measured idle on 2026-12-24) and then the slow learning tests, so that the short tests fill the
other worker around them instead of one long test starting last on an otherwise idle suite.
"""

from __future__ import annotations

import os

if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ["OMP_NUM_THREADS"] = "1"  # inherited by subprocesses
    import torch

    torch.set_num_threads(1)


def _schedule_rank(item) -> int:
    if any(m.args[:1] == ("ray",) for m in item.iter_markers("xdist_group")):
        return 0
    return 1 if item.get_closest_marker("slow") else 2


def pytest_collection_modifyitems(config, items) -> None:
    """Longest-first: the Ray group, then the slow tests, then the rest (each in file order)."""
    items.sort(key=_schedule_rank)  # stable, and the same on every worker, as xdist requires
