"""A training run, in this process or on Ray: the one switch between the two trainers.

:func:`train` sits above :mod:`looking.loop` (the in-process :class:`~looking.loop.Trainer`)
and :mod:`looking.distributed` (the Ray :class:`~looking.distributed.DistributedTrainer`,
which builds on the loop's :class:`~looking.loop.RunBase`), so neither imports the other's
caller. Ray is imported only when a run asks for actors.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from looking.checkpoint import RunLock, load_run_config
from looking.config import RunConfig
from looking.loop import RunBase, Trainer, resolve_run


def train(
    cfg: RunConfig | None,
    run_dir: Path,
    resume: bool = False,
    progress: bool = True,
    total_env_steps: int | None = None,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Run (or resume) a training run to completion; returns its summary.

    ``cfg.backend == "warp"`` runs every world batched on one device
    (:class:`looking.vector_loop.VectorTrainer`), ``cfg.actors > 0`` on Ray
    (:class:`looking.distributed.DistributedTrainer`), otherwise in this process. ``overrides`` (resume only) may change the fields in
    :data:`RESUME_OVERRIDES`; ``total_env_steps`` is a shorthand for one of them.
    """
    overrides = dict(overrides or {})
    if total_env_steps is not None:
        overrides["total_env_steps"] = total_env_steps
    if resume:
        load_run_config(Path(run_dir))  # a missing or damaged run fails here, before the lock makes a directory
    with RunLock(Path(run_dir)):  # one writer per run directory
        return _train_locked(cfg, Path(run_dir), resume, progress, overrides)


def _train_locked(cfg: RunConfig | None, run_dir: Path, resume: bool, progress: bool, overrides: dict[str, Any]) -> dict[str, Any]:
    resolved, checkpoint = resolve_run(cfg, run_dir, resume, overrides)
    trainer: RunBase
    if resolved.backend == "warp":
        from looking.vector_loop import VectorTrainer  # imports warp

        trainer = VectorTrainer(resolved, run_dir, checkpoint, progress=progress)
    elif resolved.actors > 0:
        from looking.distributed import DistributedTrainer  # imports ray

        trainer = DistributedTrainer(resolved, run_dir, checkpoint, progress=progress)
    else:
        trainer = Trainer(cfg, run_dir, resume=resume, progress=progress, overrides=overrides)
    try:
        return trainer.run()
    finally:
        trainer.close()
