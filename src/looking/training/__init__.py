"""Training runs: the three ways a run is driven, beside the pieces they share.

* :mod:`~looking.training.loop`: in this process (:class:`~looking.training.loop.Trainer`), and
  :class:`~looking.training.loop.RunBase`, what every run shares (checkpoints, resume, NaN
  checks, logs, the summary);
* :mod:`~looking.training.vector_loop`: the warp backend's batched worlds on one device;
* :mod:`~looking.training.distributed`: Ray actors feeding a replay service.

Shared by all three: :mod:`~looking.training.actor` (policy with exploration noise, frame
pairing, episodes), :mod:`~looking.training.checkpoint` and :mod:`~looking.training.logger`.
:func:`train` is the one switch between them; it imports each trainer when it is asked for, so
importing a piece of this package does not import the others, and Ray (or warp) only when a
run uses it.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from looking.config import RunConfig

if TYPE_CHECKING:
    from looking.training.loop import RunBase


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
    (:class:`looking.training.vector_loop.VectorTrainer`), ``cfg.actors > 0`` on Ray
    (:class:`looking.training.distributed.DistributedTrainer`), otherwise in this process.
    ``overrides`` (resume only) may change the fields in
    :data:`~looking.training.loop.RESUME_OVERRIDES`; ``total_env_steps`` is a shorthand for
    one of them.
    """
    from looking.training.checkpoint import RunLock, load_run_config

    overrides = dict(overrides or {})
    if total_env_steps is not None:
        overrides["total_env_steps"] = total_env_steps
    if resume:
        load_run_config(Path(run_dir))  # a missing or damaged run fails here, before the lock makes a directory
    with RunLock(Path(run_dir)):  # one writer per run directory
        return _train_locked(cfg, Path(run_dir), resume, progress, overrides)


def _train_locked(cfg: RunConfig | None, run_dir: Path, resume: bool, progress: bool, overrides: dict[str, Any]) -> dict[str, Any]:
    from looking.training.loop import Trainer, resolve_run

    resolved, checkpoint = resolve_run(cfg, run_dir, resume, overrides)
    trainer: RunBase
    if resolved.backend == "warp":
        from looking.training.vector_loop import VectorTrainer  # imports warp

        trainer = VectorTrainer(resolved, run_dir, checkpoint, progress=progress)
    elif resolved.actors > 0:
        from looking.training.distributed import DistributedTrainer  # imports ray

        trainer = DistributedTrainer(resolved, run_dir, checkpoint, progress=progress)
    else:
        trainer = Trainer(cfg, run_dir, resume=resume, progress=progress, overrides=overrides)
    try:
        return trainer.run()
    finally:
        trainer.close()
