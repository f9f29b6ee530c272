"""The ``looking`` command line: ``looking view|sensors|bench``.

Each subcommand is a plain function whose typed parameters (and docstring) become its
flags through ``tyro``; ``looking SUBCOMMAND --help`` lists them.
"""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import tyro

import looking  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
from looking.config import EnvConfig


def _setup_logging() -> None:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)


def view(
    out: Path = Path("view.png"),
    env: EnvConfig = EnvConfig(),
    seed: int = 0,
    pose: tuple[float, float, float, float] | None = (0.9, 0.6, 0.45, 0.0),
) -> Path:
    """Save a PNG like the paper's figure 1: the agent's scales side by side and nested,
    beside a third-person view of the scene.

    Args:
        out: PNG file to write.
        env: environment configuration (camera kind, resolution, occluder, ...).
        seed: reset seed (hand pose, box, lights, target).
        pose: camera bot joints (azimuth rad, elevation rad, distance m, yaw rad) to
            show; pass ``--pose None`` to keep the random pose of the reset.
    """
    import mujoco

    from looking.analysis.figures import figure1
    from looking.env.gym import make_env

    _setup_logging()
    e = make_env(env)
    e.reset(seed=seed)
    task = e.task
    if pose is not None:
        task.data.qpos[task.ids.cambot_qpos] = pose
        mujoco.mj_forward(task.model, task.data)
    scales = task.render_agent()
    overview = task.render_overview(640, 480)
    title = f"{env.camera.kind} camera, {env.camera.resolution} px, renderer: {task.renderer.gl_renderer}"
    path = figure1(scales, task.geometry, overview, env.camera.scale_fovs_deg()[: scales.shape[0]], out, title)
    e.close()
    print(path)
    return path


def sensors(env: EnvConfig = EnvConfig()) -> None:
    """List every sensor name the environment accepts as a target, with bounds and units.

    Args:
        env: environment configuration.
    """
    from looking.env.scene import build_scene
    from looking.env.sensors import build_registry

    model, _ = build_scene(env)
    for name, spec in sorted(build_registry(model).items()):
        lo, hi = spec.bounds
        print(f"{name:40s} {spec.kind:6s} [{lo:+.3f}, {hi:+.3f}] {spec.units:4s} {spec.description}")


def bench(
    which: Annotated[Literal["env"], tyro.conf.Positional],
    steps: int = 240,
    naive_steps: int = 30,
    seed: int = 0,
) -> None:
    """Run a benchmark and print its JSON (compare ratios, not absolute rates).

    Args:
        which: ``env``: agent steps/s of the foveal and conventional environments
            against physics alone and a naive renderer.
        steps: agent steps timed per variant.
        naive_steps: agent steps timed for the (slow) naive variant.
        seed: seed of the reset and the random actions.
    """
    _setup_logging()
    if which == "env":
        from looking.bench.env import run

        result = run(steps=steps, naive_steps=naive_steps, seed=seed)
    print(json.dumps(result, indent=2, default=lambda o: o.tolist() if isinstance(o, np.ndarray) else str(o)))


TRAIN_HELP = """usage: looking train [--preset {presets}] [--run-dir DIR] [--resume RUN_DIR] [--no-progress] [CONFIG FLAGS]

Train the predictor and the camera agent together in one process, writing a run directory
(config.json, checkpoints/, tb/ for TensorBoard, metrics.jsonl, curves.png, summary.json).

  --preset NAME      starting configuration: {presets} (default: smoke, under a minute on a CPU)
  --run-dir DIR      where to write (default: runs/PRESET-YYYYmmdd-HHMMSS)
  --resume RUN_DIR   continue RUN_DIR from its last checkpoint (config flags other than
                     --total-env-steps are ignored: the saved config is used)
  --no-progress      no progress bar

Config flags (they override the preset) follow.
"""


def train_cli(argv: list[str]) -> dict:
    """``looking train``: presets and run directories around :func:`looking.loop.train`."""
    import argparse
    import dataclasses
    import time

    from looking.config import PRESETS, RunConfig
    from looking.loop import train

    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--preset", default="smoke")
    parser.add_argument("--run-dir", type=Path, default=None)
    parser.add_argument("--resume", type=Path, default=None)
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("-h", "--help", action="store_true")
    known, rest = parser.parse_known_args(argv)
    names = ", ".join(PRESETS)
    if known.help:
        print(TRAIN_HELP.format(presets=names))
        tyro.cli(RunConfig, default=PRESETS["smoke"], args=["--help"], prog="looking train")
    if known.preset not in PRESETS:
        raise SystemExit(f"looking train: unknown --preset {known.preset!r}; choose one of {names}")
    base = PRESETS[known.preset]
    cfg = tyro.cli(RunConfig, default=dataclasses.replace(base, preset=known.preset), args=rest, prog="looking train")
    _setup_logging()
    if known.resume is not None:
        extend = cfg.total_env_steps if any(a.startswith("--total-env-steps") for a in rest) else None
        summary = train(None, known.resume, resume=True, progress=not known.no_progress, total_env_steps=extend)
    else:
        run_dir = known.run_dir or Path("runs") / f"{known.preset}-{time.strftime('%Y%m%d-%H%M%S')}"
        summary = train(cfg, run_dir, progress=not known.no_progress)
    print(json.dumps(summary, indent=2))
    return summary


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``looking`` console script."""
    args = sys.argv[1:] if argv is None else list(argv)
    if args and args[0] == "train":
        train_cli(args[1:])
        return
    tyro.extras.subcommand_cli_from_dict(
        {"view": view, "sensors": sensors, "bench": bench, "train": _train_placeholder},
        args=args,
        description="looking: a camera robot that learns where to look by self-prediction.",
    )


def _train_placeholder() -> None:
    """Train predictor and camera agent (``looking train --help`` for its flags)."""
    train_cli([])


if __name__ == "__main__":
    main()
