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


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``looking`` console script."""
    tyro.extras.subcommand_cli_from_dict(
        {"view": view, "sensors": sensors, "bench": bench},
        args=argv,
        description="looking: a camera robot that learns where to look by self-prediction.",
    )


if __name__ == "__main__":
    main()
