"""Errors a user can act on. The ``looking`` command prints their message on one line and
exits with status 2 (``--debug`` or ``LOOKING_DEBUG=1`` shows the traceback instead)."""

from __future__ import annotations

from pathlib import Path


class UserError(Exception):
    """Something the user can fix (a path, a damaged file, a lock, a full disk); the message
    says what is wrong and what to do."""


class RunDirError(UserError, ValueError):
    """A run directory that is missing, is not a run, or holds a damaged ``config.json``."""


class NoWeightAverage(UserError, ValueError):
    """``--policy ema`` asked of a run that keeps no average of its agent's weights."""


class CheckpointError(UserError):
    """A checkpoint that cannot be read (truncated, damaged, or holding code), or none left."""


class RunLocked(UserError):
    """Another process is writing this run directory."""


class DiskFull(UserError, OSError):
    """The disk filled while a checkpoint was written; the previous checkpoint is intact."""


class ConfigError(UserError, ValueError):
    """A configuration value out of its range, or a combination of fields that does not fit."""


class InputError(UserError, ValueError):
    """Input files that do not fit what was asked: results that disagree, evaluations that are
    not paired, a file that is not an evaluation result."""


class MissingInput(UserError, FileNotFoundError):
    """A file or directory that the command needs does not exist (the message says which
    command makes it)."""


class RunExists(UserError, FileExistsError):
    """The output directory already holds a run or a job; resume it or choose another."""


class OutputError(UserError, OSError):
    """An output path that cannot be written (its directory cannot be made, or is not a directory)."""


def make_parent(path: str | Path) -> Path:
    """Create ``path``'s directory (and its parents) for an output file; an OS refusal becomes
    an :class:`OutputError` naming the path. Returns ``path`` as a Path."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc} ({path.parent})") from exc
    return path
