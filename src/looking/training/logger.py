"""Scalars to TensorBoard and to a JSONL file, which plots and reports read back.

Each JSONL line is one record: ``{"kind": "update"|"episode"|"eval", "env_steps": ...,
"updates": ..., "wall_s": ..., <metric>: <value>, ...}``.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any

from torch.utils.tensorboard import SummaryWriter


class RunLogger:
    """Writes scalars of a run directory; on resume drops records past the checkpoint.

    Args:
        run_dir: the run directory (``tb/`` and ``metrics.jsonl`` go inside).
        resume_env_steps: when resuming, the checkpoint's env step count; records after
            it (written by the killed process after its last checkpoint) are removed so
            that curves do not double back.
        wall_offset: wall seconds the run had used before this process.
    """

    def __init__(self, run_dir: Path, resume_env_steps: int | None = None, wall_offset: float = 0.0) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / "metrics.jsonl"
        if resume_env_steps is not None and self.path.exists():
            self._truncate(resume_env_steps)
        self._file = open(self.path, "a")
        self.tb = SummaryWriter(str(self.run_dir / "tb"), purge_step=resume_env_steps)
        self._t0 = time.monotonic() - wall_offset
        self._last_flush = time.monotonic()

    @property
    def wall_s(self) -> float:
        """Seconds of this run so far, across resumes."""
        return time.monotonic() - self._t0

    def _truncate(self, env_steps: int) -> None:
        keep = []
        with open(self.path) as f:
            for line in f:
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:
                    continue  # a line cut by a kill
                if rec.get("env_steps", 0) <= env_steps:
                    keep.append(line if line.endswith("\n") else line + "\n")
        tmp = self.path.with_name(self.path.name + ".tmp")
        with open(tmp, "w") as f:
            f.writelines(keep)
        os.replace(tmp, self.path)

    def log(self, kind: str, env_steps: int, updates: int, metrics: dict[str, Any]) -> None:
        """Record ``metrics`` (numbers; non-finite ones are written as null)."""
        rec: dict[str, Any] = {"kind": kind, "env_steps": env_steps, "updates": updates, "wall_s": round(self.wall_s, 3)}
        for k, v in metrics.items():
            if isinstance(v, (int, float)):
                rec[k] = v if math.isfinite(v) else None
                if math.isfinite(v):
                    self.tb.add_scalar(f"{kind}/{k}", v, env_steps)
            else:
                rec[k] = v
        self._file.write(json.dumps(rec) + "\n")
        if time.monotonic() - self._last_flush > 10.0:  # readable while the run goes on
            self.flush()

    def flush(self) -> None:
        """Push buffered records to disk."""
        self._last_flush = time.monotonic()
        self._file.flush()
        self.tb.flush()

    def close(self) -> None:
        """Flush and close."""
        self.flush()
        self._file.close()
        self.tb.close()


def read_metrics(run_dir: Path) -> list[dict[str, Any]]:
    """All records of a run's metrics.jsonl (a cut last line is skipped)."""
    out = []
    path = Path(run_dir) / "metrics.jsonl"
    if not path.exists():
        return out
    with open(path) as f:
        for line in f:
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    return out
