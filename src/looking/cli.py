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
    which: Annotated[Literal["env", "learner", "replay", "nstep", "actors"], tyro.conf.Positional],
    steps: int = 240,
    naive_steps: int = 30,
    batch_size: int = 256,
    updates: int = 6,
    device: str = "auto",
    capacity: int = 200_000,
    compile: bool = False,
    preset: str = "paper",
    seed: int = 0,
    seconds: float = 20.0,
    rounds: int = 2,
    episodes_per_push: int = 1,
) -> None:
    """Run a benchmark and print its JSON (compare ratios, not absolute rates).

    Args:
        which: ``env``: agent steps/s of the foveal and conventional environments against
            physics alone and a naive renderer. ``learner``: updates/s, fused against
            plain, both cameras. ``replay``: bytes per transition and batch sampling time.
            ``nstep``: D4PG on the toy problem for n = 1, 3, 5 (the n-step measurement).
            ``actors``: env steps/s with 1 and 2 Ray actors feeding one replay service,
            learner paused, and their ratio.
        steps: agent steps timed per variant (env).
        naive_steps: agent steps timed for the slow naive variant (env).
        batch_size: batch size (learner, replay).
        updates: updates timed per variant (learner); hundreds of updates per toy run (nstep).
        device: torch device for the learner benchmark (auto: cuda when available).
        capacity: replay capacity to fill (replay).
        compile: also time the fused update under torch.compile (learner; compiling takes minutes on a CPU).
        preset: the networks and n-step of which preset to time (learner), whose
            environment and agent to act with (actors; default there: cpu-small).
        seed: seed of everything.
        seconds: seconds per measurement (actors).
        rounds: measurements of each actor count, alternating (actors).
        episodes_per_push: episodes per Ray call (actors).
    """
    _setup_logging()
    if which == "env":
        from looking.bench.env import run

        result = run(steps=steps, naive_steps=naive_steps, seed=seed)
    elif which == "learner":
        from looking.bench.learner import run as run_learner

        result = run_learner(batch_size=batch_size, updates=updates, device=device, seed=seed, compile=compile, preset=preset)
    elif which == "actors":
        from looking.bench.actors import run as run_actors

        result = run_actors(
            seconds=seconds,
            rounds=rounds,
            preset="cpu-small" if preset == "paper" else preset,
            episodes_per_push=episodes_per_push,
            seed=seed,
        )
    elif which == "replay":
        from looking.bench.replay import run as run_replay

        result = run_replay(capacity=capacity, batch_size=batch_size, seed=seed)
    else:
        from looking.bench.toy import run_toy

        runs = [run_toy(n_step=n, updates=updates * 100, seed=s) for n in (1, 3, 5) for s in (seed, seed + 1)]
        result = {
            "runs": runs,
            "mean_final_error": {n: float(np.mean([r["final_error"] for r in runs if r["n_step"] == n])) for n in (1, 3, 5)},
        }
    print(json.dumps(result, indent=2, default=lambda o: o.tolist() if isinstance(o, np.ndarray) else str(o)))


def evaluate(
    run_dir: Annotated[Path, tyro.conf.Positional],
    episodes_per_target: int = 5,
    policy: Literal["agent", "random", "zero"] = "agent",
    out: Path | None = None,
    seed: int = 10_000,
) -> None:
    """Evaluate a run's latest checkpoint without exploration noise; write JSON.

    Per target sensor: the prediction error L at the episode's end (Table 1), its
    improvement over the episode (figure 4a) and its episode mean (figure 4b), the target's
    image location at the end per scale, and the camera's end position and trajectory.

    Args:
        run_dir: the run directory.
        episodes_per_target: episodes for each target sensor.
        policy: ``agent`` (the trained policy), ``random`` (uniform actions) or ``zero``
            (the camera holds still), each with the run's predictor.
        out: JSON file (default: RUN_DIR/eval/POLICY.json).
        seed: seed of the evaluation episodes.
    """
    from looking.evaluation.rollouts import evaluate_run

    _setup_logging()
    result = evaluate_run(str(run_dir), episodes_per_target, policy, seed)
    path = out or run_dir / "eval" / f"{policy}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(result))
    tmp.replace(path)
    print(json.dumps({"out": str(path), "policy": policy, "env_steps": result["env_steps"], "summary": result["summary"]}, indent=2))


TRAIN_HELP = """usage: looking train [--preset {presets}] [--run-dir DIR] [--resume RUN_DIR] [--no-progress] [CONFIG FLAGS]

Train the predictor and the camera agent together, writing a run directory (config.json,
checkpoints/, tb/ for TensorBoard, metrics.jsonl, curves.png, summary.json). By default
everything runs in this process; --actors N runs N acting processes on Ray (started on this
machine, or joined with --ray-address) feeding a replay service and this process's learner.

  --preset NAME      starting configuration: {presets} (default: smoke, under a minute on a CPU)
  --run-dir DIR      where to write (default: runs/PRESET-YYYYmmdd-HHMMSS)
  --resume RUN_DIR   continue RUN_DIR from its last checkpoint with its saved config; only
                     {overrides} may change
  --no-progress      no progress bar

Config flags (they override the preset) follow.
"""


def _flag_fields(args: list[str]) -> list[str]:
    """Config field names of the ``--a.b-c`` flags in ``args`` (``--a.b-c`` -> ``a.b_c``)."""
    return [a[2:].split("=", 1)[0].replace("-", "_") for a in args if a.startswith("--")]


def train_cli(argv: list[str]) -> dict:
    """``looking train``: presets and run directories around :func:`looking.loop.train`."""
    import argparse
    import dataclasses
    import time

    from looking.config import PRESETS, RunConfig
    from looking.loop import RESUME_OVERRIDES, train

    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--preset", default="smoke")
    parser.add_argument("--run-dir", type=Path, default=None)
    parser.add_argument("--resume", type=Path, default=None)
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("-h", "--help", action="store_true")
    known, rest = parser.parse_known_args(argv)
    names = ", ".join(PRESETS)
    if known.help:
        flags = ", ".join("--" + f.replace("_", "-") for f in RESUME_OVERRIDES)
        print(TRAIN_HELP.format(presets=names, overrides=flags))
        tyro.cli(RunConfig, default=PRESETS["smoke"], args=["--help"], prog="looking train")
    if known.preset not in PRESETS:
        raise SystemExit(f"looking train: unknown --preset {known.preset!r}; choose one of {names}")
    base = PRESETS[known.preset]
    cfg = tyro.cli(RunConfig, default=dataclasses.replace(base, preset=known.preset), args=rest, prog="looking train")
    _setup_logging()
    if known.resume is not None:
        given = _flag_fields(rest)
        ignored = sorted(set(given) - set(RESUME_OVERRIDES))
        if ignored:
            raise SystemExit(
                f"looking train --resume keeps the saved config; only {', '.join(RESUME_OVERRIDES)} may change, not {', '.join(ignored)}"
            )
        overrides = {name: getattr(cfg, name) for name in given}
        summary = train(None, known.resume, resume=True, progress=not known.no_progress, overrides=overrides)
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
        {"view": view, "sensors": sensors, "bench": bench, "evaluate": evaluate, "train": _train_placeholder},
        args=args,
        description="looking: a camera robot that learns where to look by self-prediction.",
    )


def _train_placeholder() -> None:
    """Train predictor and camera agent (``looking train --help`` for its flags)."""
    train_cli([])


if __name__ == "__main__":
    main()
