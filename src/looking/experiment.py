"""``looking experiment``: every run a table or figure needs, resumable, then the report.

Experiments (each job is one directory under ``OUT``; a job is done when it holds
``eval/agent.json``, so an interrupted sweep continues where it stopped):

* ``table1``: Blind, Random, Geometric, Ours and Oracle for each camera and seed.
* ``noise``: Ours at sensor noise alpha in ``alphas`` (figure 5; the paper used a
  conventional 47 x 47 camera).
* ``fovea``: Ours with the fovea at horizontal offsets ``offsets`` (figure 7).
* ``occluder``: Ours trained with the occluding board (figure 9).

Training runs use ``--actors`` Ray actors when given (``looking train --actors``).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from looking.checkpoint import latest_checkpoint, write_atomic_text
from looking.config import PRESETS, RunConfig
from looking.evaluation.baselines import TRAINED_METHODS, run_baseline

log = logging.getLogger(__name__)

EXPERIMENTS = ("table1", "noise", "fovea", "occluder")


@dataclass(frozen=True)
class Job:
    """One run of an experiment."""

    name: str
    method: str
    camera: str
    seed: int
    base: RunConfig


def plan(
    experiment: str,
    base: RunConfig,
    seeds: int,
    cameras: tuple[str, ...] = ("conventional", "foveal"),
    alphas: tuple[float, ...] = (0.0, 0.05, 0.1, 0.2, 0.4),
    offsets: tuple[float, ...] = (-0.5, 0.0, 0.5),
    noise_resolution: int = 47,
) -> list[Job]:
    """The jobs of ``experiment`` for seeds 0 .. seeds-1."""
    if experiment not in EXPERIMENTS:
        raise ValueError(f"experiment={experiment!r} is unknown; allowed {', '.join(EXPERIMENTS)}")
    if seeds < 1:
        raise ValueError(f"seeds={seeds} is out of range; allowed >= 1")
    env = base.env
    jobs: list[Job] = []
    for seed in range(seeds):
        if experiment == "table1":
            for camera in cameras:
                for method in ("blind", "random", "geometric", "ours", "oracle"):
                    jobs.append(Job(f"{method}-{camera}-s{seed}", method, camera, seed, base))
        elif experiment == "noise":
            camera = dataclasses.replace(env.camera, kind="conventional", resolution=noise_resolution)
            for alpha in alphas:
                cfg = dataclasses.replace(base, env=env.replace(camera=camera, sensor_noise_alpha=float(alpha)))
                jobs.append(Job(f"noise{alpha:g}-s{seed}", "ours", "conventional", seed, cfg))
        elif experiment == "fovea":
            for offset in offsets:
                cfg = dataclasses.replace(base, env=env.replace(camera=dataclasses.replace(env.camera, fovea_offset=float(offset))))
                jobs.append(Job(f"fovea{offset:+g}-s{seed}", "ours", "foveal", seed, cfg))
        else:
            cfg = dataclasses.replace(base, env=env.replace(occluder=True))
            jobs.append(Job(f"occluder-s{seed}", "ours", "foveal", seed, cfg))
    return jobs


def _clear_unstarted(path: Path) -> None:
    """A training job killed before its first checkpoint restarts from scratch."""
    if (path / "config.json").exists() and latest_checkpoint(path) is None:
        log.warning("%s has no checkpoint yet; starting it again", path)
        shutil.rmtree(path)


def run_experiment(
    experiment: str,
    out: Path,
    preset: str = "smoke",
    seeds: int = 1,
    actors: int = 0,
    episodes_per_target: int = 5,
    progress: bool = True,
    report: bool = True,
    overrides: dict[str, Any] | None = None,
    **plan_kwargs: Any,
) -> dict[str, Any]:
    """Run (or continue) every job of ``experiment`` into ``out``, then ``looking report``."""
    if preset not in PRESETS:
        raise ValueError(f"preset={preset!r} is unknown; allowed {', '.join(PRESETS)}")
    base = dataclasses.replace(PRESETS[preset], preset=preset, actors=actors, **(overrides or {}))
    jobs = plan(experiment, base, seeds, **plan_kwargs)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    status_path = out / "experiment.json"
    status = {"experiment": experiment, "preset": preset, "seeds": seeds, "jobs": {j.name: "pending" for j in jobs}}
    bar = tqdm(jobs, desc=experiment, unit="job", disable=not progress)
    for job in bar:
        path = out / job.name
        bar.set_postfix_str(job.name)
        if (path / "eval" / "agent.json").exists():
            status["jobs"][job.name] = "done"
            continue
        if job.method in TRAINED_METHODS:
            _clear_unstarted(path)
        run_baseline(job.method, job.base, job.camera, job.seed, path, episodes_per_target, progress=progress)
        status["jobs"][job.name] = "done"
        write_atomic_text(status_path, json.dumps(status, indent=2))
    result: dict[str, Any] = {"out": str(out), "jobs": len(jobs)}
    if report:
        from looking.analysis.report import make_report

        result["report"] = make_report([out], out / "report")
    return result
