"""The ``looking`` command line: ``looking train|evaluate|baseline|report|experiment|video|view|sensors|subjects|bench``.

Each subcommand is a plain function whose typed parameters (and docstring) become its
flags through ``tyro``; ``looking SUBCOMMAND --help`` lists them.
"""

from __future__ import annotations

import dataclasses
import errno
import io
import json
import logging
import os
import sys
import traceback
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import tyro

import looking  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
from looking.config import EnvConfig
from looking.errors import UserError


def _reflow_field_help() -> None:
    """Let tyro join a field docstring's wrapped lines. tyro keeps a line break before every
    line that does not start with a letter, and it sees the docstring's indentation first, so
    each wrapped line of help would start a new line of ``--help``: here the lines of a
    paragraph are joined first, and only blank lines and ``- `` items break them."""
    import inspect

    from tyro import _strings

    if getattr(_strings.remove_single_line_breaks, "_looking", False):
        return
    original = _strings.remove_single_line_breaks

    def reflow(helptext: str) -> str:
        lines = inspect.cleandoc(helptext).split("\n")
        out: list[str] = []
        for line in lines:
            starts_item = line.lstrip().startswith(("- ", "* "))
            if out and line.strip() and out[-1].strip() and not starts_item:
                out[-1] += " " + line.strip()
            else:
                out.append(line)
        return original("\n".join(out))

    reflow._looking = True  # type: ignore[attr-defined]
    _strings.remove_single_line_breaks = reflow


_reflow_field_help()


def _join_arg_lines(doc: str | None) -> str | None:
    """A function docstring with each ``Args:`` entry on one line, so that tyro (which keeps
    an argument's line breaks) wraps its help to the terminal instead of at the source's breaks."""
    if not doc:
        return doc
    out: list[str] = []
    in_args, indent_of_name = False, None
    for line in doc.split("\n"):
        stripped = line.strip()
        if stripped == "Args:":
            in_args, indent_of_name = True, None
        elif in_args and not stripped:
            in_args = False
        elif in_args:
            indent = len(line) - len(line.lstrip())
            indent_of_name = indent if indent_of_name is None else indent_of_name
            if indent > indent_of_name and out:
                out[-1] += " " + stripped
                continue
        out.append(line)
    return "\n".join(out)


class _ParseErrors(io.StringIO):
    """Stands in for stderr while tyro parses a command line, so that a parsing error (tyro
    draws it as a box) can be printed as one line; the real stderr is back once the command
    starts (:func:`_setup_logging`)."""

    def __init__(self) -> None:
        super().__init__()
        self.real = sys.stderr


def _parse_error_line(text: str) -> str:
    """The message inside tyro's error box, as one line."""
    keep = []
    for line in text.splitlines():
        line = line.strip().strip("│╭╮╰╯─").strip()
        if line and not line.startswith("For full helptext") and not set(line) <= set("─ "):
            keep.append(line)
    return " ".join(keep) or "invalid command line"


def _setup_logging() -> None:
    if isinstance(sys.stderr, _ParseErrors):  # parsing is over: the command's own output goes to stderr again
        sys.stderr = sys.stderr.real
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)


def _at_least(flag: str, value: int, lowest: int) -> None:
    if value < lowest:
        raise UserError(f"{flag} {value} is out of range; allowed >= {lowest}")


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
    from looking.analysis.figures import render_figure1
    from looking.env.subjects import with_default_targets

    _setup_logging()
    path = render_figure1(with_default_targets(env), out, seed=seed, pose=pose)
    print(path)
    return path


def sensors(env: EnvConfig = EnvConfig()) -> None:
    """List every sensor name the environment accepts as a target, with bounds and units
    (``--env.subject NAME`` for another subject's).

    Args:
        env: environment configuration.
    """
    _setup_logging()
    from looking.env.scene import build_scene
    from looking.env.sensors import build_registry
    from looking.env.subjects import subject_for

    model, _ = build_scene(env)
    for name, spec in sorted(build_registry(model, subject_for(env)).items()):
        lo, hi = spec.bounds
        print(f"{name:40s} {spec.kind:6s} [{lo:+.3f}, {hi:+.3f}] {spec.units:4s} {spec.description}")


def subjects() -> None:
    """List the registered subjects (``--env.subject NAME``), one a line: its name, then what it
    is and its default targets. Any MJCF file is one more: ``--env.subject-mjcf PATH
    --env.subject-center-body NAME`` (docs/subjects.md)."""
    _setup_logging()
    from looking.env.subjects import SUBJECTS

    for name, subject in SUBJECTS.items():
        print(f"{name:14s} {subject.description}; targets: {', '.join(subject.targets)}")


def calibrate(
    episodes: int = 100,
    seed: int = 0,
    env: EnvConfig = EnvConfig(),
    out: Path | None = None,
) -> None:
    """The Blind predictor's error at its TD fixed point, per target, beside the paper's
    Blind (c) row (both the distributional TD loss L, nats; KL too). Computed from the
    hand's sensor sequences with a still camera: no network, no rendering.

    Args:
        episodes: episodes of sensor readings (12 s each by default).
        seed: seed of the resets and the hand's motion.
        env: environment configuration (targets, hand speed, episode length, ...).
        out: also write the JSON here.
    """
    from looking.env.subjects import with_default_targets
    from looking.evaluation.calibration import calibrate_blind, calibration_markdown
    from looking.training.checkpoint import write_atomic_text

    _setup_logging()
    _at_least("--episodes", episodes, 1)
    result = calibrate_blind(with_default_targets(env), episodes=episodes, seed=seed)
    if out is not None:
        write_atomic_text(out, json.dumps(result, indent=2))
    print(calibration_markdown(result))
    print(json.dumps(result, indent=2))


def bench(
    which: Annotated[Literal["env", "learner", "replay", "nstep", "actors", "train", "rows"], tyro.conf.Positional],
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
    backend: Literal["mujoco", "warp"] = "mujoco",
    num_worlds: int = 4,
    camera: Literal["conventional", "foveal"] = "foveal",
    threads: int = 0,
    precision: tuple[Literal["fp32", "bf16"], ...] = ("fp32",),
    physics_timestep: tuple[float, ...] = (),
) -> None:
    """Run a benchmark and print its JSON (compare ratios, not absolute rates).

    Args:
        which: ``env``: agent steps/s of the foveal and conventional environments against
            physics alone and a naive renderer. ``learner``: updates/s of the preset's
            update and its variants (bf16, relabelling, weight average, predictor only), both cameras. ``replay``: bytes per transition and batch sampling time.
            ``nstep``: D4PG on the toy problem for n = 1, 3, 5 (the n-step measurement).
            ``actors``: env steps/s with 1 and 2 Ray actors feeding one replay service,
            learner paused, and their ratio. ``train``: real training of ``--preset``
            (default there: cpu-demo) for ``--steps`` env steps (default there: 6000) in each
            ``--precision`` and ``--physics-timestep``: acting and learning shares, agent
            steps/s and updates/s. ``rows``: Table 1's still rows (Blind and the Oracle's poses)
            of ``--preset`` (default there: cpu-paper) per hour, each alone against all from one
            hand (``--steps`` episodes collected each way, ``--updates`` predictor updates timed).
        steps: agent steps timed per variant (env, train).
        naive_steps: agent steps timed for the slow naive variant (env).
        batch_size: batch size (learner, replay).
        updates: updates timed per variant (learner); hundreds of updates per toy run (nstep).
        device: torch device for the learner benchmark (auto: cuda when available).
        capacity: replay capacity to fill (replay).
        compile: also time the update under torch.compile (learner; compiling takes minutes on a CPU).
        preset: the networks and n-step of which preset to time (learner), whose
            environment and agent to act with (actors; default there: cpu-small).
        seed: seed of everything.
        seconds: seconds per measurement (actors).
        rounds: measurements of each actor count, alternating (actors).
        episodes_per_push: episodes per Ray call (actors).
        backend: ``warp``: the batched MuJoCo Warp environment (env; needs ``pip install -e
            ".[warp]"``): agent steps/s, physics-only steps/s and render share on ``--device``
            (auto: cuda when available, else warp's CPU device).
        num_worlds: worlds stepped together (env with --backend warp).
        camera: the camera (env with --backend warp).
        threads: torch intra-op threads of every variant (train; 0: torch's default).
        precision: the learner precisions to time (train; a bf16 run is reported as
            ``PRESET-bf16``; bf16 pays only on CPUs with bf16 units).
        physics_timestep: MuJoCo integration steps to time, in seconds
            (``EnvConfig.physics_timestep``; train, each crossed with the rest, reported as
            ``PRESET-tsS`` with S in ms where it is not the preset's). Empty: the preset's only.
    """
    _setup_logging()
    if which == "env" and backend == "warp":
        from looking.bench.env import run_warp
        from looking.machine import resolve_device

        result = run_warp(num_worlds=num_worlds, steps=steps, device=str(resolve_device(device)), camera=camera, seed=seed)
    elif which == "env":
        from looking.bench.env import run

        result = run(steps=steps, naive_steps=naive_steps, seed=seed)
    elif which == "learner":
        from looking.bench.learner import run as run_learner

        result = run_learner(
            batch_size=batch_size, updates=updates, device=device, seed=seed, compile=compile, preset=preset
        )
    elif which == "actors":
        from looking.bench.actors import run as run_actors

        result = run_actors(
            seconds=seconds,
            rounds=rounds,
            preset="cpu-small" if preset == "paper" else preset,
            episodes_per_push=episodes_per_push,
            seed=seed,
        )
    elif which == "train":
        from looking.bench.train import run as run_train

        _at_least("--threads", threads, 0)
        result = run_train(
            preset="cpu-demo" if preset == "paper" else preset,
            steps=6000 if steps == 240 else steps,
            seed=seed,
            threads=threads,
            precisions=tuple(dict.fromkeys(precision)),
            physics_timesteps=tuple(dict.fromkeys(physics_timestep)),
        )
    elif which == "rows":
        from looking.bench.rows import run as run_rows

        result = run_rows(
            preset="cpu-paper" if preset == "paper" else preset,
            episodes=2 if steps == 240 else steps,
            updates=30 if updates == 6 else updates,
            seed=seed,
            threads=threads or 1,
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
    from looking.machine import machine

    result = {**result, "machine": machine()}
    print(json.dumps(result, indent=2, default=lambda o: o.tolist() if isinstance(o, np.ndarray) else str(o)))


def evaluate(
    run_dir: Annotated[Path, tyro.conf.Positional],
    episodes_per_target: int = 5,
    policy: Literal["agent", "ema", "swapped", "random", "zero"] | None = None,
    out: Path | None = None,
    seed: int = 10_000,
    milestone: int | None = None,
    no_progress: bool = False,
    hide_occluder: bool = False,
    targets: tuple[str, ...] = (),
) -> None:
    """Evaluate a run's latest checkpoint (or a milestone) without exploration noise; write JSON.

    Per target sensor: the prediction error L at the episode's end (Table 1), its
    improvement over the episode (figure 4a) and its episode mean (figure 4b), the target's
    image location at the end per scale, and the camera's end position and trajectory.

    Args:
        run_dir: the run directory.
        episodes_per_target: episodes for each target sensor.
        policy: default: the policy the run is judged by (``ema`` where it keeps an average
            of its agent's weights, --agent.eval-ema-rate, else ``agent``). ``agent``: the
            trained policy's own weights; ``ema``: that average; ``swapped``: the run's
            policy told the next target's one-hot, scored on the episode's own target (the
            swapped-target test); ``random`` (uniform actions) or ``zero`` (the camera holds
            still); each with the run's predictor. The output names the policy evaluated.
        out: JSON file (default: RUN_DIR/eval/POLICY.json; with --milestone
            RUN_DIR/eval/POLICY-step_N.json).
        seed: seed of the evaluation episodes.
        milestone: evaluate the run's first milestone at or after this many env steps
            (train with --milestone-every-steps) instead of its latest checkpoint; a run
            still training can be evaluated this way.
        no_progress: no progress bar.
        hide_occluder: for a run trained with --env.occluder: the same episodes (same
            --seed) with each board drawn and then moved out of the scene, to compare the
            policy's paths with and without it (figure 9; default out gains -hidden).
        targets: evaluate only these target sensors (default: all of the run's); two
            evaluations with the same --targets and --seed play the same episodes (not
            those of an evaluation of all targets). The default out gains -TARGET+TARGET.
    """
    from looking.evaluation.rollouts import milestone_at, write_evaluation

    _setup_logging()
    _at_least("--episodes-per-target", episodes_per_target, 1)
    checkpoint = milestone_at(run_dir, milestone) if milestone is not None else None
    path, result = write_evaluation(
        run_dir,
        episodes_per_target,
        policy,
        seed,
        out,
        checkpoint=checkpoint,
        progress=not no_progress,
        hide_occluder=hide_occluder,
        targets=targets or None,
    )
    print(json.dumps({"out": str(path), "policy": result["policy"], "env_steps": result["env_steps"], "summary": result["summary"]}, indent=2))


def time_to_effect(
    run_dirs: Annotated[tuple[Path, ...], tyro.conf.Positional],
    episodes_per_target: int = 24,
    seed: int = 31_337,
    alpha: float = 0.05,
    from_steps: int = 0,
    targets: tuple[str, ...] = (),
    milestones_only: bool = False,
    policy: Literal["agent", "ema"] | None = None,
    no_progress: bool = False,
) -> None:
    """The earliest point of a run at which its policy passes the demo's improvement test:
    on every target (or every one of TARGETS), the improvement over a noise-free episode beats the random-action
    policy's and the still camera's (two-sided paired t-tests at ALPHA, same episodes).
    Evaluates every milestone (train with --milestone-every-steps N) and the latest
    checkpoint; writes RUN_DIR/eval/time_to_effect.json (the latest scan) and a copy named by
    the scan's settings (time_to_effect-e48-s31337-from40000.json: a scan with other settings
    does not overwrite it), and prints a table. Given several
    runs (training seeds), scans each on the same evaluation episodes, then prints their
    first and lasting passing points with the median and the worst.

    Args:
        run_dirs: the run directories (one or more).
        episodes_per_target: evaluation episodes per target at every point.
        seed: seed of the evaluation episodes (use one you did not tune on).
        alpha: significance level of each test.
        from_steps: skip the milestones before this many env steps (the earliest passing point
            is then the earliest from here on).
        targets: evaluate only these targets, and require them to pass (default: all of
            the run's).
        milestones_only: leave out the latest checkpoint (follow a run that is still
            training: each call evaluates only the milestones that are new since the last).
        policy: default: the policy each run is judged by (``ema`` where it keeps a weight
            average, --agent.eval-ema-rate, else ``agent``). ``agent``: the run's own policy;
            ``ema``: its weight average (written to RUN_DIR/eval/time_to_effect-ema.json).
        no_progress: no progress bar.
    """
    from looking.analysis.effect import effect_markdown, runs_markdown
    from looking.analysis.effect import time_to_effect as scan
    from looking.evaluation.rollouts import evaluation_policy
    from looking.training.checkpoint import load_run_config

    _setup_logging()
    _at_least("--episodes-per-target", episodes_per_target, 2)  # a paired t-test needs two episodes
    if not 0.0 < alpha < 1.0:
        raise UserError(f"--alpha {alpha} is out of range; allowed (0, 1)")
    if not run_dirs:
        raise UserError("time-to-effect needs at least one run directory")
    summaries = {}
    for run_dir in run_dirs:
        chosen = policy or evaluation_policy(load_run_config(run_dir))
        summary = scan(run_dir, episodes_per_target, seed, alpha, progress=not no_progress, from_steps=from_steps, targets=targets or None, milestones_only=milestones_only, policy=chosen)
        if len(run_dirs) > 1:
            print(f"## {run_dir}\n")
        print(effect_markdown(summary) + "\n")
        summaries[str(run_dir)] = summary
    if len(run_dirs) > 1:
        print(runs_markdown(summaries))


def baseline(
    name: Annotated[Literal["blind", "random", "geometric", "oracle", "ours"], tyro.conf.Positional],
    camera: Literal["conventional", "foveal"] = "foveal",
    preset: str = "smoke",
    seed: int = 0,
    out: Path | None = None,
    episodes_per_target: int = 5,
    actors: int = 0,
    total_env_steps: int | None = None,
    poses: tuple[int, ...] = (),
    no_progress: bool = False,
) -> None:
    """Train and evaluate one Table 1 method; writes OUT/eval/agent.json like looking evaluate.

    blind: a predictor on a camera facing away from the hand. random: the training run with
    policy and critic learning rates 0. geometric: random, with the camera's yaw servoed at
    the hand. oracle: a predictor per fixed pose around the hand, the best pose per sensor.
    ours: the method. Rerunning the same command continues an interrupted job.

    Args:
        name: the method.
        camera: conventional or foveal.
        preset: budgets and networks (looking train --preset).
        seed: seed of the run.
        out: output directory (default runs/baselines/NAME-CAMERA-sSEED).
        episodes_per_target: evaluation episodes per target sensor.
        actors: Ray actors for the training-run methods (0: in process).
        total_env_steps: override the preset's step budget.
        poses: oracle only: compute just these of its poses (0-based), e.g. ``--poses 0 1 2``
            here and ``--poses 3 4 5`` in a second process or on a second machine with the
            same OUT; the one that finds every pose done writes the result (default: all).
        no_progress: no progress bars.
    """
    from looking.evaluation.baselines import ORACLE_POSES, oracle_poses_left, run_baseline
    from looking.presets import PRESETS, preset_config

    _setup_logging()
    if preset not in PRESETS:
        raise UserError(f"unknown --preset {preset!r}; choose one of {', '.join(PRESETS)}")
    budget = {"total_env_steps": total_env_steps} if total_env_steps is not None else {}
    base = preset_config(preset, actors=actors, **budget)
    if poses and name != "oracle":
        raise UserError(f"--poses is the oracle's; {name} has no pose sweep")
    path = out or Path("runs") / "baselines" / f"{name}-{camera}-s{seed}"
    result = run_baseline(name, base, camera, seed, path, episodes_per_target, progress=not no_progress, pose_indices=poses or None)
    if result is None:  # the oracle's share done, others' poses still to come
        left = oracle_poses_left(path, len(ORACLE_POSES))
        print(json.dumps({"out": str(path), "method": name, "poses_done": sorted(set(range(len(ORACLE_POSES))) - set(left)), "poses_left": left}, indent=2))
        return
    data = json.loads(result.read_text())
    print(json.dumps({"out": str(result), "method": name, "camera": camera, "summary": data["summary"]}, indent=2))


def report(
    runs: Annotated[list[Path], tyro.conf.Positional] = [],  # noqa: B006 (tyro reads the default)
    out: Path = Path("report"),
    no_video: bool = False,
    seed: int = 0,
    claims: Path | None = None,
) -> None:
    """Table 1 (Markdown and CSV, mean ± 1.96σ over seeds, significance against Ours) and
    figures 1, 4 to 9 and an episode video, from run, baseline or experiment directories.

    Args:
        runs: directories (searched for eval/agent.json) or result JSON files.
        out: report directory.
        no_video: skip the episode video.
        seed: seed of the rendered episodes (figures 6a, 9, video).
        claims: a results page's claims manifest (docs/results/cpu-paper/claims.json): its
            claims table, recomputed from the files it names, to OUT/claims.md and .json.
    """
    from looking.analysis.report import make_report

    _setup_logging()
    if claims is not None:
        from looking.analysis.claims import claims_markdown, compute_claims
        from looking.training.checkpoint import write_atomic_text

        computed = compute_claims(claims)
        table = claims_markdown(computed)
        write_atomic_text(out / "claims.json", json.dumps(computed, indent=1))
        write_atomic_text(out / "claims.md", table)
        print(table)
        if not runs:
            return
    if not runs:
        from looking.errors import ConfigError

        raise ConfigError("give run, baseline or experiment directories to report on, or --claims MANIFEST")
    result = make_report(runs, out, video=not no_video, seed=seed)
    if (out / "table1.md").exists():  # absent for a figure sweep alone (fovea offsets, say)
        print((out / "table1.md").read_text())
    print(json.dumps(result, indent=2))


def experiment(
    name: Annotated[Literal["table1", "noise", "fovea", "occluder", "demo"], tyro.conf.Positional],
    seeds: int | None = None,
    first_seed: int = 0,
    preset: str | None = None,
    out: Path | None = None,
    actors: int = 0,
    episodes_per_target: int | None = None,
    cameras: tuple[Literal["conventional", "foveal"], ...] = ("conventional", "foveal"),
    alphas: tuple[float, ...] = (0.0, 0.05, 0.1, 0.2, 0.4),
    offsets: tuple[float, ...] = (-0.5, 0.0, 0.5),
    total_env_steps: int | None = None,
    parallel_jobs: int = 1,
    cpus_per_job: float = 1.0,
    ray_address: str | None = None,
    backend: Literal["mujoco", "warp"] = "mujoco",
    num_worlds: int = 64,
    targets: tuple[str, ...] = (),
    no_baselines: bool = False,
    no_time_to_effect: bool = False,
    no_report: bool = False,
    no_progress: bool = False,
    env_flags: Annotated[tuple[str, ...], tyro.conf.Suppress] = (),
) -> None:
    """Launch every run a table or figure needs (resumable: rerun to continue), then report.

    Environment flags of ``looking train`` (``--env.reset-distance 0.2 0.4``,
    ``--env.camera.kind foveal``, ...) change the preset's environment for every run.

    table1: Blind, Random, Geometric, Ours, Oracle per camera and seed. noise: Ours at
    each sensor-noise alpha (figure 5, conventional 47 px camera). fovea: Ours at each
    fovea offset (figure 7). occluder: Ours with the occluder (figure 9). demo: Ours,
    Random and Blind per seed, then the paired tests of learning to look (agent against
    a random-action policy and a still camera, end L against Random and Blind) and their
    report in OUT/report/demo.md (docs/results-cpu-demo.md).

    Args:
        name: the experiment.
        seeds: how many training seeds: FIRST_SEED .. FIRST_SEED+SEEDS-1 (default 2 for
            demo, else 1).
        first_seed: the first training seed (e.g. 2 to leave out seeds 0 and 1, tuned on).
        preset: budgets and networks of every run (looking train --preset; default cpu-demo
            for demo, else smoke).
        out: experiment directory (default runs/experiments/NAME-PRESET).
        actors: Ray actors per training run (0: in process).
        episodes_per_target: evaluation episodes per target sensor (default 48 for demo, else 5).
        cameras: cameras of table1.
        alphas: noise levels of noise.
        offsets: fovea offsets of fovea.
        total_env_steps: override the preset's step budget.
        parallel_jobs: jobs at once, as Ray tasks (1: one after the other, in process).
        cpus_per_job: CPUs Ray reserves for each job (with parallel_jobs > 1).
        ray_address: Ray cluster to run the jobs on (default: a local Ray); OUT must then
            be on a filesystem every node shares.
        backend: ``warp``: train (and evaluate) every training run with NUM_WORLDS worlds
            batched on one device (MuJoCo Warp; the predictor-only baselines stay on the CPU).
        num_worlds: worlds per warp run.
        targets: demo: the targets that must pass for the effect to count as observed and in
            the time to effect (default: all the preset's; e.g. wrist_flexion wrist_deviation
            for a five-target preset). table1: the targets whose Ours end view becomes a
            still pose of the Oracle's (one predictor fit each; default all).
        no_baselines: demo: train Ours alone, without the Random and Blind baselines (the
            improvement, behaviour and tracking tests need only Ours' own evaluations).
        no_time_to_effect: demo: skip scanning every milestone for the time to effect (the
            final policy's tests stay).
        no_report: skip the report at the end.
        no_progress: no progress bars.
        env_flags: the ``--env.*`` flags, applied to the preset's environment (:func:`experiment_cli` sets them apart).
    """
    from looking.experiment import experiment_default, run_experiment
    from looking.presets import PRESETS

    _setup_logging()
    preset = preset or experiment_default(name, "preset")  # it names the default directory
    if preset not in PRESETS:
        raise UserError(f"unknown --preset {preset!r}; choose one of {', '.join(PRESETS)}")
    path = out or Path("runs") / "experiments" / f"{name}-{preset}"
    overrides: dict[str, object] = {"total_env_steps": total_env_steps} if total_env_steps is not None else {}
    if env_flags:
        from looking.env.subjects import with_default_targets

        env = tyro.cli(_EnvFlags, default=_EnvFlags(PRESETS[preset].env), args=list(env_flags), prog="looking experiment").env
        overrides["env"] = with_default_targets(env)
    if backend == "warp":
        overrides.update(backend="warp", num_worlds=num_worlds)
    kwargs = {"table1": {"cameras": cameras}, "noise": {"alphas": alphas}, "fovea": {"offsets": offsets}, "demo": {"baselines": not no_baselines}}.get(name, {})
    result = run_experiment(
        name,
        path,
        preset,
        seeds,
        actors,
        episodes_per_target,
        progress=not no_progress,
        report=not no_report,
        overrides=overrides or None,
        parallel_jobs=parallel_jobs,
        cpus_per_job=cpus_per_job,
        ray_address=ray_address,
        judge_targets=targets or None,
        first_seed=first_seed,
        time_to_effect=not no_time_to_effect,
        **kwargs,
    )
    if name == "demo" and not no_report:
        print(Path(result["report"]).read_text())
    print(json.dumps(result, indent=2))


def video(
    run_dir: Annotated[Path, tyro.conf.Positional],
    target: str | None = None,
    out: Path | None = None,
    seed: int = 0,
    policy: Literal["agent", "ema"] | None = None,
) -> None:
    """An episode of a trained run as MP4 (or GIF): the third-person view above the agent's
    scales, without exploration noise.

    Args:
        run_dir: the run directory.
        target: target sensor name (default: the first of the run's targets).
        out: .mp4 or .gif file (default RUN_DIR/videos/episode_TARGET_sSEED.mp4).
        seed: reset seed of the episode.
        policy: default: the policy the run is judged by (``ema`` where it keeps a weight
            average, else ``agent``); ``agent``: its policy's own weights; ``ema``: the average.
    """
    from looking.analysis.episodes import record_run_episodes, write_video
    from looking.evaluation.rollouts import evaluation_policy
    from looking.training.checkpoint import load_run_config

    _setup_logging()
    cfg = load_run_config(run_dir)
    names = cfg.env.target_sensors
    name = target or names[0]
    if name not in names:
        raise UserError(f"--target {name!r} is not one of the run's targets {', '.join(names)}")
    chosen = policy or evaluation_policy(cfg)
    (rec,) = record_run_episodes(run_dir, [{"seed": seed, "target": names.index(name)}], overview=True, policy=chosen)
    path = write_video(rec, out or run_dir / "videos" / f"episode_{name}_s{seed}.mp4")
    print(json.dumps({"out": str(path), "policy": chosen}))


TRAIN_HELP = """usage: looking train [--preset {presets}] [--run-dir DIR] [--resume RUN_DIR] [--no-progress] [CONFIG FLAGS]

Train the predictor and the camera agent together, writing a run directory (config.json,
checkpoints/, tb/ for TensorBoard, metrics.jsonl, curves.png, summary.json). By default
everything runs in this process; --actors N runs N acting processes on Ray (started on this
machine, or joined with --ray-address) feeding a replay service and this process's learner;
--backend warp --num-worlds N steps N worlds batched on one device with MuJoCo Warp
(pip install -e ".[warp]"), replay in that device's memory.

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
    """``looking train``: presets and run directories around :func:`looking.training.train`."""
    import argparse
    import time

    from looking.config import RunConfig
    from looking.presets import PRESETS
    from looking.training import train
    from looking.training.loop import RESUME_OVERRIDES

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
        raise UserError(f"unknown --preset {known.preset!r}; choose one of {names}")
    base = PRESETS[known.preset]
    cfg = tyro.cli(RunConfig, default=base, args=rest, prog="looking train")

    from looking.env.subjects import with_default_targets

    cfg = dataclasses.replace(cfg, env=with_default_targets(cfg.env))
    _setup_logging()
    if known.resume is not None:
        given = _flag_fields(rest)
        ignored = sorted(set(given) - set(RESUME_OVERRIDES))
        if ignored:
            raise UserError(f"--resume keeps the saved config; only {', '.join(RESUME_OVERRIDES)} may change, not {', '.join(ignored)}")
        overrides = {name: getattr(cfg, name) for name in given}
        summary = train(None, known.resume, resume=True, progress=not known.no_progress, overrides=overrides)
    else:
        run_dir = known.run_dir or Path("runs") / f"{known.preset}-{time.strftime('%Y%m%d-%H%M%S')}"
        summary = train(cfg, run_dir, progress=not known.no_progress)
    print(json.dumps(summary, indent=2))
    return summary


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    if isinstance(exc, OSError) and exc.filename and exc.strerror and not isinstance(exc, UserError):
        text = f"{exc.filename}: {exc.strerror}"
    return "; ".join(line.strip() for line in text.splitlines() if line.strip())


def _is_user_error(exc: BaseException) -> bool:
    """A mistake the user can fix, as classified where it was raised (:mod:`looking.errors`),
    or the machine's own state: a full disk, a permission, a missing optional extra."""
    from looking.env.warp_backend import MissingBackend

    environment = isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EPERM)
    return isinstance(exc, (UserError, MissingBackend)) or environment


#: What the command prints under the traceback of an exception that is not a user's mistake.
BUG_REPORT = (
    "{prefix}: this is a bug in looking, not a mistake in the command. Please report it with the command line, "
    "the traceback above, `pip show looking mujoco torch` and, for a run, its config.json."
)


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``looking`` console script.

    A user's mistake or a damaged input (a missing or damaged run directory or checkpoint,
    an unknown sensor, an invalid value, a locked run, a full disk, a missing extra) ends
    with one line on stderr and exit status 2, and writes nothing; ``--debug`` (anywhere on
    the command line) or ``LOOKING_DEBUG=1`` shows the traceback instead. Any other exception
    is a bug: its traceback is printed, then one line saying what to include in a report.
    """
    args = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in args or os.environ.get("LOOKING_DEBUG", "") not in ("", "0")
    args = [a for a in args if a != "--debug"]
    command = args[0] if args and not args[0].startswith("-") else ""
    prefix = f"looking{' ' + command if command else ''}"
    parsing = sys.stderr = _ParseErrors()
    try:
        _main(args)
    except SystemExit as exc:
        if sys.stderr is parsing and exc.code not in (0, None):  # tyro refused the command line
            sys.stderr = parsing.real
            print(f"{prefix}: {_parse_error_line(parsing.getvalue())} ({prefix} --help)", file=sys.stderr)
            raise SystemExit(2) from None
        raise
    except Exception as exc:
        if debug:
            raise
        if not _is_user_error(exc):
            if sys.stderr is parsing:
                sys.stderr = parsing.real
            traceback.print_exc()
            print(BUG_REPORT.format(prefix=prefix), file=sys.stderr)
            raise SystemExit(1) from None
        print(f"{prefix}: {_one_line(exc)} (--debug shows the traceback)", file=sys.stderr)
        raise SystemExit(2) from None
    finally:
        if sys.stderr is parsing:
            sys.stderr = parsing.real
            sys.stderr.write(parsing.getvalue())  # e.g. --help's output, when tyro writes it here


@dataclasses.dataclass
class _EnvFlags:
    """The ``--env.*`` flags of ``looking experiment``, parsed against the preset's environment."""

    env: EnvConfig


def _split_env_flags(args: list[str]) -> tuple[list[str], list[str]]:
    """``args`` without its ``--env.*`` flags (each with the values after it), and those flags."""
    rest: list[str] = []
    env: list[str] = []
    into = rest
    for arg in args:
        if arg.startswith("--"):
            into = env if arg.startswith("--env.") else rest
        into.append(arg)
    return rest, env


def experiment_cli(args: list[str]) -> None:
    """``looking experiment``: its own flags through tyro, and ``--env.*`` flags applied to the
    preset's environment (as ``looking train`` applies them) for every run of the experiment."""
    import functools

    rest, env_flags = _split_env_flags(args)
    command = functools.partial(experiment, env_flags=tuple(env_flags)) if env_flags else experiment
    tyro.cli(command, args=rest, prog="looking experiment")


def _main(args: list[str]) -> None:
    if args and args[0] == "train":
        train_cli(args[1:])
        return
    if args and args[0] == "experiment":
        experiment_cli(args[1:])
        return
    commands = {
        "view": view,
        "sensors": sensors,
        "subjects": subjects,
        "calibrate": calibrate,
        "bench": bench,
        "evaluate": evaluate,
        "time-to-effect": time_to_effect,
        "train": _train_placeholder,
        "baseline": baseline,
        "report": report,
        "experiment": experiment,
        "video": video,
    }
    tyro.extras.subcommand_cli_from_dict(
        commands,
        args=args,
        description="looking: a camera robot that learns where to look by self-prediction.",
    )


def _train_placeholder() -> None:
    """Train predictor and camera agent (``looking train --help`` for its flags)."""
    train_cli([])


for _command in (view, sensors, subjects, calibrate, bench, evaluate, time_to_effect, baseline, report, experiment, video):
    _command.__doc__ = _join_arg_lines(_command.__doc__)  # once, at import: tyro reads them at each parse


if __name__ == "__main__":
    main()
