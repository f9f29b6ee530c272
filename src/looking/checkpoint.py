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

import os
import shutil
from pathlib import Path
from typing import Any

import torch

from looking.replay import Replay


def write_atomic_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a synced temporary file and a rename, so that a
    reader (or a resumed run) never sees half a file. Creates the parent directory."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def save_checkpoint(run_dir: Path, env_steps: int, state: dict[str, Any], replay: Replay | None, keep: int = 2) -> Path:
    """Write a checkpoint for ``env_steps``; keeps the newest ``keep``. Returns its directory."""
    root = Path(run_dir) / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    name = f"step_{env_steps:010d}"
    final = root / name
    tmp = root / (name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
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
    done = sorted(p for p in root.iterdir() if p.is_dir() and p.name.startswith("step_") and not p.name.endswith(".tmp"))
    for old in done[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    for stale in root.glob("*.tmp"):
        if stale.is_dir():
            shutil.rmtree(stale, ignore_errors=True)
    return final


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


def load_state(checkpoint: Path) -> dict[str, Any]:
    """The state dict saved in a checkpoint directory (loaded on the CPU)."""
    return torch.load(Path(checkpoint) / "state.pt", map_location="cpu", weights_only=False)
