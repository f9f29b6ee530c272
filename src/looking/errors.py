"""Errors a user can act on. The ``looking`` command prints their message on one line and
exits with status 2 (``--debug`` or ``LOOKING_DEBUG=1`` shows the traceback instead)."""

from __future__ import annotations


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
