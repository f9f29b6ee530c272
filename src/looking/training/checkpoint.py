"""Atomic checkpoints: everything a run needs to resume, written so a kill leaves no half file.

Layout under ``RUN_DIR/checkpoints``::

    step_0000012345/state.pt     networks, optimizers, counters, RNG states, config
    step_0000012345/replay.npz   the replay buffer (optional)
    latest                       name of the newest complete checkpoint

A checkpoint directory is written as ``*.tmp`` and renamed when complete; ``latest`` is
replaced atomically after that. A run killed at any moment (kill -9 included) thus
resumes from the last complete checkpoint.
"""

from __future__ import annotations

import errno
import fcntl
import json
import logging
import os
import pickle
import shutil
import socket
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from looking.errors import CheckpointError, DiskFull, RunDirError, RunLocked, make_parent
from looking.replay import Replay

log = logging.getLogger(__name__)


def write_atomic(path: Path, write: Callable[[Path], None]) -> None:
    """Have ``write(tmp)`` write a temporary file beside ``path``, sync it and rename it to
    ``path``, so that a reader (or a resumed run) never sees half a file. Creates the parent
    directory."""
    path = make_parent(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        write(tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)  # a full disk or a kill leaves the old file, never half a new one
        raise


def write_atomic_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (:func:`write_atomic`)."""
    write_atomic(path, lambda tmp: tmp.write_text(text))


def save_checkpoint(run_dir: Path, env_steps: int, state: dict[str, Any], replay: Replay | None, keep: int = 2) -> Path:
    """Write a checkpoint for ``env_steps``; keeps the newest ``keep``. Returns its directory."""
    root = Path(run_dir) / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    name = f"step_{env_steps:010d}"
    final = root / name
    tmp = root / (name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        tmp.mkdir()
        torch.save(state, tmp / "state.pt")
        if replay is not None:
            replay.save(tmp / "replay.npz")
        for f in tmp.iterdir():
            with open(f, "rb") as fh:
                os.fsync(fh.fileno())
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
        write_atomic_text(root / "latest", name)
    except (OSError, RuntimeError) as exc:
        # torch.save reports a failed write as a RuntimeError around the OSError.
        shutil.rmtree(tmp, ignore_errors=True)
        if _is_disk_full(exc):
            previous = latest_checkpoint(run_dir)
            kept = f"the previous checkpoint {previous} is intact" if previous else "no earlier checkpoint exists"
            raise DiskFull(
                errno.ENOSPC,
                f"no space left on the device while writing checkpoint {final}; {kept}: free space, then looking train --resume {run_dir}",
            ) from exc
        raise
    done = sorted(p for p in root.iterdir() if p.is_dir() and p.name.startswith("step_") and not p.name.endswith(".tmp"))
    for old in done[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    for stale in root.glob("*.tmp"):
        if stale.is_dir():
            shutil.rmtree(stale, ignore_errors=True)
    return final


def save_milestone(run_dir: Path, env_steps: int, state: dict[str, Any]) -> Path:
    """Keep ``state`` (no replay) as ``RUN_DIR/milestones/step_N``, written as ``*.tmp`` and
    renamed when complete; milestones are never pruned. Returns its directory."""
    root = Path(run_dir) / "milestones"
    root.mkdir(parents=True, exist_ok=True)
    final = root / f"step_{env_steps:010d}"
    tmp = root / (final.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    torch.save(state, tmp / "state.pt")
    with open(tmp / "state.pt", "rb") as fh:
        os.fsync(fh.fileno())
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    return final


def milestones(run_dir: Path) -> list[Path]:
    """A run's complete milestone directories, oldest first."""
    root = Path(run_dir) / "milestones"
    return sorted(p for p in root.glob("step_*") if p.is_dir() and not p.name.endswith(".tmp") and (p / "state.pt").is_file())


def latest_checkpoint(run_dir: Path) -> Path | None:
    """The newest complete checkpoint directory of a run, or None."""
    root = Path(run_dir) / "checkpoints"
    pointer = root / "latest"
    if pointer.is_file():
        candidate = root / pointer.read_text().strip()
        if (candidate / "state.pt").is_file():
            return candidate
    done = sorted(p for p in root.glob("step_*") if p.is_dir() and not p.name.endswith(".tmp") and (p / "state.pt").is_file())
    return done[-1] if done else None


def step_of(path: Path) -> int:
    """The env steps in a checkpoint's or milestone's directory name (``step_N``)."""
    return int(Path(path).name.removeprefix("step_"))


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (its type's name when it has none)."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _is_disk_full(exc: BaseException) -> bool:
    while exc is not None:
        if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
            return True
        if "No space left on device" in str(exc):
            return True
        exc = exc.__cause__ or exc.__context__
    return False


def load_state(checkpoint: Path) -> dict[str, Any]:
    """The state dict saved in a checkpoint directory (loaded on the CPU).

    Loaded with ``weights_only=True``: tensors, numbers, strings and containers only, so a
    shared checkpoint cannot import or run anything. Raises :class:`CheckpointError` for a
    file that is truncated, damaged or pickles anything else.
    """
    path = Path(checkpoint) / "state.pt"
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        if "Weights only load failed" in str(exc):
            raise CheckpointError(f"{path} holds more than data (refused, nothing in it was run: {_unsafe_global(exc)})") from exc
        raise CheckpointError(f"{path} is damaged ({first_line(exc)})") from exc
    except FileNotFoundError as exc:
        raise CheckpointError(f"{path} is missing") from exc
    except (RuntimeError, EOFError, OSError, ValueError, zipfile.BadZipFile) as exc:
        raise CheckpointError(f"{path} is truncated or damaged ({first_line(exc)})") from exc
    if not isinstance(state, dict) or "learner" not in state:
        raise CheckpointError(f"{path} is not a looking checkpoint (no learner state)")
    return state


def _unsafe_global(exc: BaseException) -> str:
    for line in str(exc).splitlines():
        if "Unsupported global" in line or "GLOBAL" in line:
            return line.strip().rstrip(".")
    return "an object that is not plain data"


def load_replay(replay: Replay, path: Path) -> None:
    """``replay.load(path)``, with a truncated or damaged file reported as CheckpointError."""
    try:
        replay.load(path)
    except (OSError, EOFError, KeyError, ValueError, zipfile.BadZipFile) as exc:
        raise CheckpointError(f"{path} is truncated or damaged ({first_line(exc)})") from exc


def checkpoints(run_dir: Path) -> list[Path]:
    """A run's complete checkpoint directories, newest first (the one ``latest`` names first)."""
    root = Path(run_dir) / "checkpoints"
    done = sorted(
        (p for p in root.glob("step_*") if p.is_dir() and not p.name.endswith(".tmp") and (p / "state.pt").is_file()), reverse=True
    )
    newest = latest_checkpoint(run_dir)
    return ([newest] if newest else []) + [p for p in done if p != newest]


def first_readable(run_dir: Path, restore: Any = load_state) -> tuple[Path, Any]:
    """The newest checkpoint for which ``restore(checkpoint)`` succeeds, and its result.

    A checkpoint whose files cannot be read (``restore`` raises :class:`CheckpointError`)
    is skipped with a warning naming it; with none left, :class:`CheckpointError`."""
    skipped = []
    for checkpoint in checkpoints(run_dir):
        try:
            return checkpoint, restore(checkpoint)
        except CheckpointError as exc:
            log.warning("skipping checkpoint %s: %s", checkpoint, exc)
            skipped.append(checkpoint.name)
    what = f"none of its checkpoints ({', '.join(skipped)}) can be read" if skipped else "it has no complete checkpoint"
    raise CheckpointError(f"{run_dir}: {what}; start a new run")


def load_run_config(run_dir: Path) -> Any:
    """The validated :class:`~looking.config.RunConfig` saved in a run directory.

    Raises :class:`RunDirError` with a message saying what is wrong: the directory is
    missing or not a run (no ``config.json``), or its config is damaged or invalid."""
    from looking.config import run_config_from_dict

    run = Path(run_dir)
    if not run.exists():
        raise RunDirError(f"{run} does not exist; give the directory of a training run (looking train --run-dir)")
    if not run.is_dir():
        raise RunDirError(f"{run} is not a directory; give the directory of a training run")
    path = run / "config.json"
    if not path.is_file():
        raise RunDirError(f"{run} is not a run directory (no config.json); give the directory a looking train wrote")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise RunDirError(f"{path} is damaged ({exc}); the run cannot be read") from exc
    if not isinstance(data, dict):
        raise RunDirError(f"{path} is damaged (not a JSON object); the run cannot be read")
    try:
        return run_config_from_dict(data)
    except (TypeError, ValueError) as exc:
        raise RunDirError(f"{path} is not a valid run config ({exc})") from exc


class RunLock:
    """One writer per run directory: an exclusive ``flock`` on ``RUN_DIR/lock``, which holds
    the writer's pid and host.

    The kernel drops the lock when its process ends, however it ends (kill -9 included), so
    a stale lock file never blocks the next run; on NFS, flock is a POSIX lock that the lock
    manager drops when the client's machine is lost. A second writer gets :class:`RunLocked`
    naming the holder. A run directory that the lock created and that stayed empty is
    removed again on release, so a run that fails before writing anything leaves nothing.
    """

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / "lock"
        self._fh: Any = None
        self._created = False

    def __enter__(self) -> RunLock:
        self._created = not self.run_dir.exists()
        self.run_dir.mkdir(parents=True, exist_ok=True)
        fh = open(self.path, "a+")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "an unknown process"
            fh.close()
            raise RunLocked(f"{self.run_dir} is being written by {holder}; wait for it to end, or choose another --run-dir") from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()} on {socket.gethostname()}\n")
        fh.flush()
        self._fh = fh
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fh is None:
            return
        if self._created and {p.name for p in self.run_dir.iterdir()} == {"lock"}:
            self.path.unlink(missing_ok=True)  # nothing was written: leave nothing behind
            self._fh.close()
            self.run_dir.rmdir()
        else:
            fcntl.flock(self._fh, fcntl.LOCK_UN)
            self._fh.close()
        self._fh = None
