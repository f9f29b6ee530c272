"""Training runs: one loop (:class:`~looking.training.loop.Run`) and an acting source for each
way a run is driven:

* :class:`~looking.training.loop.InProcess`: environments stepped in this process;
* :class:`~looking.training.batched.BatchedWorlds`: the warp backend's worlds on one device;
* :class:`~looking.training.distributed.RayActors`: Ray actors feeding a replay service.

Shared by all: :mod:`~looking.training.actor` (policy with exploration noise, frame pairing,
episodes), :mod:`~looking.training.checkpoint` (checkpoints, the run lock),
:mod:`~looking.training.logger` and :mod:`~looking.training.curves`. :func:`train` picks the
source; it imports each when it is asked for, so Ray (or warp) is imported only by a run that
uses it.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from looking.config import RunConfig

if TYPE_CHECKING:
    import torch

    from looking.training.loop import ActingSource


def acting_source(cfg: RunConfig, device: torch.device) -> ActingSource:
    """The acting source ``cfg`` asks for: batched worlds for ``backend="warp"``, Ray actors
    for ``actors > 0``, otherwise this process."""
    if cfg.backend == "warp":
        from looking.training.batched import BatchedWorlds  # imports warp

        return BatchedWorlds(cfg, device)
    if cfg.actors > 0:
        from looking.training.distributed import RayActors  # imports ray

        return RayActors(cfg, device)
    from looking.training.loop import InProcess

    return InProcess(cfg, device)


def train(
    cfg: RunConfig | None,
    run_dir: Path,
    resume: bool = False,
    progress: bool = True,
    total_env_steps: int | None = None,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Run (or resume) a training run to completion; returns its summary.

    ``overrides`` (resume only) may change the fields in
    :data:`~looking.training.loop.RESUME_OVERRIDES`; ``total_env_steps`` is a shorthand for
    one of them.
    """
    from looking.training.checkpoint import RunLock, load_run_config
    from looking.training.loop import Run, resolve_run

    overrides = dict(overrides or {})
    if total_env_steps is not None:
        overrides["total_env_steps"] = total_env_steps
    if resume:
        load_run_config(Path(run_dir))  # a missing or damaged run fails here, before the lock makes a directory
    with RunLock(Path(run_dir)):  # one writer per run directory
        resolved, checkpoint = resolve_run(cfg, Path(run_dir), resume, overrides)
        run = Run(resolved, Path(run_dir), checkpoint, acting_source, progress=progress)
        try:
            return run.run()
        finally:
            run.close()
