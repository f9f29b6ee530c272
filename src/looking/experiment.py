"""``looking experiment``: every run a table or figure needs, resumable, then the report.

Experiments (each job is one directory under ``OUT``; a job is done when it holds
``eval/agent.json``, so an interrupted sweep continues where it stopped):

* ``table1``: Blind, Random, Geometric, Ours and Oracle for each camera and seed. Blind and
  the Oracle's poses are one job, ``still-CAMERA-sSEED``, that plays their episodes once and
  fits each row's predictor (:mod:`looking.evaluation.still_rows`); it writes the
  ``blind-`` and ``oracle-`` directories as those baselines alone would. It runs after
  Ours: besides its sweep, the Oracle has Ours' typical end view of each target (``targets``)
  as a still pose (:func:`~looking.evaluation.baselines.agent_end_poses`), so Table 1 can tell
  a worse view from a worse predictor at a good one.
* ``noise``: Ours at sensor noise alpha in ``alphas`` (figure 5; the paper used a
  conventional 47 x 47 camera).
* ``fovea``: Ours with the fovea at horizontal offsets ``offsets`` (figure 7).
* ``occluder``: Ours trained with the occluding board (figure 9).
* ``demo``: for each seed, Ours, the Random baseline and Blind on the preset's camera
  (default preset ``cpu-demo``); then Ours' own predictor with a random-action policy, a
  still camera and its policy told another target (swapped) on the same evaluation
  episodes, the paired tests of "learning to look, observed", the behaviours of the
  paper's section 4 (:mod:`looking.analysis.behaviours`) and their report
  (:mod:`looking.analysis.demo`).

Jobs run one after the other in this process, or with ``parallel_jobs`` > 1 as Ray tasks
(``cpus_per_job`` CPUs each, at most ``parallel_jobs`` at once) on a local Ray or the
cluster at ``ray_address``; on a cluster, ``OUT`` must be on a filesystem every node shares.
Training runs use ``--actors`` Ray actors when given (``looking train --actors``).
``OUT/experiment.json`` records each job's status and, for the jobs that ran, when, on which
host and in which process (``runs``).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import shutil
import signal
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from looking.config import RunConfig
from looking.errors import ConfigError
from looking.evaluation import baselines
from looking.evaluation.baselines import run_baseline
from looking.evaluation.methods import TRAINED_METHODS
from looking.presets import preset_config
from looking.training.checkpoint import latest_checkpoint, write_atomic_text

log = logging.getLogger(__name__)

EXPERIMENTS = ("table1", "noise", "fovea", "occluder", "demo")

#: Per experiment, defaults that differ from the others': ``demo`` trains the cpu-demo
#: preset on two seeds and evaluates 48 paired episodes per target.
EXPERIMENT_DEFAULTS: dict[str, dict[str, Any]] = {
    "demo": {"preset": "cpu-demo", "seeds": 2, "episodes_per_target": 48},
}
DEFAULTS = {"preset": "smoke", "seeds": 1, "episodes_per_target": 5}


def experiment_default(experiment: str, name: str) -> Any:
    """The default of ``name`` (preset, seeds, episodes_per_target) for ``experiment``."""
    return EXPERIMENT_DEFAULTS.get(experiment, {}).get(name, DEFAULTS[name])


#: Seconds a Ctrl-C waits for the running jobs to save their checkpoints and stop.
CANCEL_WAIT_S = 120.0


@dataclass(frozen=True)
class Job:
    """One run of an experiment (``table1`` runs Blind and the Oracle's sweep as its ``still`` job)."""

    name: str
    method: str
    camera: str
    seed: int
    base: RunConfig
    needs: tuple[str, ...] = ()
    """Jobs whose results this one reads (``table1``'s still job reads Ours' end views): it
    starts only once they are done, in process and as Ray tasks alike."""

    @property
    def directory(self) -> str:
        """The job's directory under the experiment's."""
        return self.name

    def done(self, out: Path) -> bool:
        """Whether the job's result is on disk; for the still rows (``still``), both the Blind
        row's result and the Oracle's (a still job whose poses are all done but whose Oracle
        result is not runs again, and only assembles that result from the pose files)."""
        if self.method == "still":
            return all((Path(out) / d / "eval" / "agent.json").exists() for d in self.still_directories)
        return (Path(out) / self.directory / "eval" / "agent.json").exists()

    @property
    def still_directories(self) -> tuple[str, str]:
        """A ``still`` job's Blind and Oracle directories."""
        suffix = self.name.removeprefix("still-")
        return f"blind-{suffix}", f"oracle-{suffix}"


def plan(
    experiment: str,
    base: RunConfig,
    seeds: int,
    cameras: tuple[str, ...] = ("conventional", "foveal"),
    alphas: tuple[float, ...] = (0.0, 0.05, 0.1, 0.2, 0.4),
    offsets: tuple[float, ...] = (-0.5, 0.0, 0.5),
    noise_resolution: int = 47,
    first_seed: int = 0,
    baselines: bool = True,
) -> list[Job]:
    """The jobs of ``experiment`` for seeds ``first_seed`` .. ``first_seed + seeds - 1``;
    ``baselines=False`` (``demo``): Ours alone, without the Random and Blind baselines' runs."""
    if experiment not in EXPERIMENTS:
        raise ConfigError(f"experiment={experiment!r} is unknown; allowed {', '.join(EXPERIMENTS)}")
    if seeds < 1:
        raise ConfigError(f"seeds={seeds} is out of range; allowed >= 1")
    if isinstance(first_seed, bool) or not isinstance(first_seed, int) or first_seed < 0:
        raise ConfigError(f"first_seed={first_seed!r} is out of range; allowed integers >= 0")
    env = base.env
    jobs: list[Job] = []
    for seed in seed_range(first_seed, seeds):
        if experiment == "table1":
            for camera in cameras:
                for method in ("random", "geometric", "ours"):
                    jobs.append(Job(f"{method}-{camera}-s{seed}", method, camera, seed, base))
                # Blind and every Oracle pose watch one hand: one job (evaluation/still_rows.py),
                # after Ours, whose typical end view per target is one of the Oracle's poses.
                jobs.append(Job(f"still-{camera}-s{seed}", "still", camera, seed, base, needs=(f"ours-{camera}-s{seed}",)))
        elif experiment == "noise":
            camera = dataclasses.replace(env.camera, kind="conventional", resolution=noise_resolution)
            for alpha in alphas:
                cfg = dataclasses.replace(base, env=env.replace(camera=camera, sensor_noise_alpha=float(alpha)))
                jobs.append(Job(f"noise{alpha:g}-s{seed}", "ours", "conventional", seed, cfg))
        elif experiment == "demo":
            camera = env.camera.kind
            for method in ("ours", "random", "blind") if baselines else ("ours",):
                jobs.append(Job(f"{method}-s{seed}", method, camera, seed, base))
        elif experiment == "fovea":
            for offset in offsets:
                cfg = dataclasses.replace(base, env=env.replace(camera=dataclasses.replace(env.camera, fovea_offset=float(offset))))
                jobs.append(Job(f"fovea{offset:+g}-s{seed}", "ours", "foveal", seed, cfg))
        else:
            cfg = dataclasses.replace(base, env=env.replace(occluder=True))
            jobs.append(Job(f"occluder-s{seed}", "ours", "foveal", seed, cfg))
    return jobs


def seed_range(first_seed: int, seeds: int) -> list[int]:
    """The training seeds of an experiment: ``seeds`` of them from ``first_seed`` on (a
    later start keeps tuning seeds out of a report: ``--first-seed 2 --seeds 2``)."""
    return list(range(first_seed, first_seed + seeds))


def _clear_unstarted(path: Path) -> None:
    """A training job killed before its first checkpoint restarts from scratch."""
    if (path / "config.json").exists() and latest_checkpoint(path) is None:
        log.warning("%s has no checkpoint yet; starting it again", path)
        shutil.rmtree(path)


def _run_job(job: Job, path: Path, episodes_per_target: int, progress: bool, targets: tuple[str, ...] | None = None) -> dict[str, Any]:
    """Run (or continue) one job into ``path``; returns where and when it ran. ``targets``
    (``table1``): the targets whose Ours end view becomes an Oracle pose (default all)."""
    start = time.time()
    if job.method in TRAINED_METHODS:
        _clear_unstarted(path)
    if job.method == "still":
        blind, oracle = (path.parent / d for d in job.still_directories)
        agent_poses = None
        for name in job.needs:
            ours = path.parent / name / "eval" / "agent.json"
            if ours.exists():
                agent_poses = baselines.agent_end_poses(json.loads(ours.read_text()), targets)
            else:
                log.warning("%s has no result: the Oracle of %s gets no agent views", ours.parent.parent, job.name)
        baselines.run_still_rows(job.base, job.camera, job.seed, blind, oracle, episodes_per_target, progress, agent_poses=agent_poses)
    else:
        run_baseline(job.method, job.base, job.camera, job.seed, path, episodes_per_target, progress=progress)
    return {"start": start, "end": time.time(), "host": socket.gethostname(), "pid": os.getpid()}


def run_experiment(
    experiment: str,
    out: Path,
    preset: str | None = None,
    seeds: int | None = None,
    actors: int = 0,
    episodes_per_target: int | None = None,
    progress: bool = True,
    report: bool = True,
    overrides: dict[str, Any] | None = None,
    parallel_jobs: int = 1,
    cpus_per_job: float = 1.0,
    ray_address: str | None = None,
    judge_targets: tuple[str, ...] | None = None,
    first_seed: int = 0,
    time_to_effect: bool = True,
    **plan_kwargs: Any,
) -> dict[str, Any]:
    """Run (or continue) every job of ``experiment`` into ``out``, then ``looking report``.

    ``preset``, ``seeds`` and ``episodes_per_target`` default per experiment
    (:func:`experiment_default`: cpu-demo, 2 and 48 for ``demo``; smoke, 1 and 5 otherwise).
    The seeds are ``first_seed`` .. ``first_seed + seeds - 1``.

    ``parallel_jobs`` > 1 runs jobs as Ray tasks (see the module docstring). A job that fails
    stops the sweep: no new job starts, those running finish, then the error is raised;
    rerunning continues from the finished jobs and the runs' checkpoints.
    ``judge_targets`` (``demo``): the targets that must pass for the effect to count as
    observed and for a milestone to count in the time to effect (default: every target);
    (``table1``) the targets whose Ours end view is an Oracle pose (default: every target).
    ``time_to_effect=False`` (``demo``): skip the scan of every milestone (the largest cost
    after training); the tests of the final policy stay.
    """
    preset = preset or experiment_default(experiment, "preset")
    seeds = seeds if seeds is not None else experiment_default(experiment, "seeds")
    if episodes_per_target is None:
        episodes_per_target = experiment_default(experiment, "episodes_per_target")
    if parallel_jobs < 1:
        raise ConfigError(f"parallel_jobs={parallel_jobs} is out of range; allowed >= 1")
    if cpus_per_job <= 0:
        raise ConfigError(f"cpus_per_job={cpus_per_job} is out of range; allowed > 0")
    # ray_address also reaches the runs, for their actors when the jobs run one by one here.
    base = preset_config(preset, actors=actors, ray_address=ray_address, **(overrides or {}))
    unknown = [t for t in judge_targets or () if t not in base.env.target_sensors]
    if unknown:  # checked before any job starts: a typo would otherwise judge (or give views to) nothing
        raise ConfigError(f"targets {unknown} are not the preset's targets; allowed {', '.join(base.env.target_sensors)}")
    jobs = plan(experiment, base, seeds, first_seed=first_seed, **plan_kwargs)
    seed_list = seed_range(first_seed, seeds)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    status_path = out / "experiment.json"
    status: dict[str, Any] = {
        "experiment": experiment,
        "preset": preset,
        "seeds": seed_list,
        "jobs": {j.name: "pending" for j in jobs},
        "runs": json.loads(status_path.read_text()).get("runs", {}) if status_path.exists() else {},
    }
    todo = []
    for job in jobs:
        if job.done(out):
            status["jobs"][job.name] = "done"
        else:
            todo.append(job)
    write_atomic_text(status_path, json.dumps(status, indent=2))
    bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc=experiment, unit="job", disable=not progress)

    def finished(job: Job, run: dict[str, Any]) -> None:
        status["jobs"][job.name] = "done"
        status["runs"][job.name] = run
        write_atomic_text(status_path, json.dumps(status, indent=2))
        bar.update(1)

    try:
        if parallel_jobs == 1:
            for job in todo:  # (the plan lists a job after those it needs)
                bar.set_postfix_str(job.name)
                finished(job, _run_job(job, out / job.directory, episodes_per_target, progress, judge_targets))
        elif todo:  # (nothing left to do needs no Ray)
            _run_parallel(
                todo, out, episodes_per_target, parallel_jobs, cpus_per_job, ray_address, finished, bar.set_postfix_str, judge_targets,
                done={name for name, state in status["jobs"].items() if state == "done"},
            )
    finally:
        bar.close()
    result: dict[str, Any] = {"out": str(out), "jobs": len(jobs)}
    if experiment == "demo":
        _evaluate_demo_policies(out, seed_list, episodes_per_target)
        if time_to_effect:
            _demo_time_to_effect(out, seed_list, episodes_per_target, progress, judge_targets)
        if report:
            from looking.analysis.demo import make_demo_report

            analysis = make_demo_report(out, seed_list, preset, episodes_per_target, targets=judge_targets)
            result["report"] = str(out / "report" / "demo.md")
            result["observed"] = analysis["observed"]
        return result
    if report:
        from looking.analysis.report import make_report

        result["report"] = make_report([out], out / "report")
    return result


def _evaluate_demo_policies(out: Path, seeds: list[int], episodes_per_target: int) -> None:
    """Ours' predictor with a random-action policy, a still camera and its own policy told
    the next target's one-hot (the swapped-target test), on the very episodes its agent was
    evaluated on (``ours-sK/eval/{random,zero,swapped}.json``; done ones are kept); for a run
    with the occluding board also its agent with the board hidden (``agent-hidden.json``)."""
    from looking.evaluation.baselines import EVAL_SEED_OFFSET
    from looking.evaluation.rollouts import write_evaluation
    from looking.training.checkpoint import load_run_config

    for seed in seeds:
        run = out / f"ours-s{seed}"
        cfg = load_run_config(run)
        for policy in ("random", "zero", "swapped") if len(cfg.env.target_sensors) > 1 else ("random", "zero"):
            if not (run / "eval" / f"{policy}.json").exists():
                log.info("evaluating %s with the %s camera policy", run, policy)
                write_evaluation(run, episodes_per_target, policy, seed + EVAL_SEED_OFFSET)
        if cfg.env.occluder and not (run / "eval" / "agent-hidden.json").exists():
            log.info("evaluating %s with the board hidden", run)
            write_evaluation(run, episodes_per_target, "agent", seed + EVAL_SEED_OFFSET, hide_occluder=True)


def _demo_time_to_effect(out: Path, seeds: list[int], episodes_per_target: int, progress: bool, targets: tuple[str, ...] | None = None) -> None:
    """Each Ours run's time to effect (``ours-sK/eval/time_to_effect.json``) when it kept
    milestones: the earliest one whose policy passes the improvement tests (on ``targets``,
    default all), on ``episodes_per_target`` episodes per target of an evaluation seed of its
    own (20000 + K). A run that keeps a weight average (``AgentConfig.eval_ema_rate``) is
    scanned with it too, on the same episodes (``time_to_effect-ema.json``)."""
    from looking.analysis.effect import effect_summary_path, time_to_effect
    from looking.training.checkpoint import load_run_config, milestones

    for seed in seeds:
        run = out / f"ours-s{seed}"
        if not milestones(run):
            continue
        policies = ("agent", "ema") if load_run_config(run).agent.eval_ema_rate is not None else ("agent",)
        for policy in policies:
            if not effect_summary_path(run, policy).exists():
                log.info("time to effect of %s (%s)", run, policy)
                time_to_effect(
                    run, episodes_per_target=episodes_per_target, seed=20_000 + seed, progress=progress, targets=targets, policy=policy
                )


#: Seconds between updates of a parallel sweep's line of running jobs.
PROGRESS_EVERY_S = 10.0


def last_env_steps(metrics: Path) -> int | None:
    """The env steps of a run's last complete ``metrics.jsonl`` record, or None (no file yet,
    or a job that keeps no metrics, such as a predictor-only baseline)."""
    try:
        with open(metrics, "rb") as f:
            f.seek(max(0, f.seek(0, os.SEEK_END) - 16_384))
            tail = f.read().decode(errors="replace").splitlines()
    except OSError:
        return None
    for line in reversed(tail):
        try:
            return int(json.loads(line)["env_steps"])
        except (ValueError, KeyError, TypeError):
            continue  # a line cut by the seek or still being written
    return None


def jobs_progress(out: Path, jobs: list[Job]) -> str:
    """One line: each running job's env steps out of its budget, read from its metrics."""
    parts = []
    for job in jobs:
        steps = last_env_steps(out / job.directory / "metrics.jsonl")
        parts.append(f"{job.name} {steps:,}/{job.base.total_env_steps:,} steps" if steps is not None else f"{job.name} running")
    return ", ".join(parts)


def next_ready(pending: list[Job], done: set[str]) -> Job | None:
    """The first of ``pending`` whose every needed job is in ``done``; None when none is."""
    return next((job for job in pending if set(job.needs) <= done), None)


def _run_parallel(
    todo: list[Job],
    out: Path,
    episodes_per_target: int,
    parallel_jobs: int,
    cpus_per_job: float,
    ray_address: str | None,
    finished: Callable[[Job, dict[str, Any]], None],
    show: Callable[[str], None] = lambda line: None,
    targets: tuple[str, ...] | None = None,
    done: set[str] | None = None,
) -> None:
    """Run ``todo`` (not empty) as Ray tasks, at most ``parallel_jobs`` at once, calling ``finished``
    as each ends; the first failure stops new submissions and is raised once the running
    tasks are done. A job starts once every job it ``needs`` is in ``done`` (the jobs
    finished before) or has finished here. ``show`` gets, every few seconds, where the
    running jobs are (the tasks run without progress bars of their own: their output would
    interleave)."""
    import ray

    from looking.training.distributed import init_ray

    started_ray = init_ray(ray_address)
    # Ctrl-C must reach this loop even when the parent shell left SIGINT ignored (a
    # backgrounded CI job, say); a training run's own handler does the same.
    in_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.default_int_handler) if in_main else None
    try:
        # Jobs that wait for CPUs their own actors hold would wait forever: refuse instead.
        actors = max(job.base.actors for job in todo)
        at_once = min(parallel_jobs, len(todo))
        need = at_once * (cpus_per_job + actors)
        have = ray.cluster_resources().get("CPU", 0.0)
        if need > have:
            raise ConfigError(
                f"{at_once} parallel jobs x ({cpus_per_job:g} CPUs + {actors} actors) need {need:g} CPUs; "
                f"the Ray cluster has {have:g}: lower --parallel-jobs, --cpus-per-job or --actors"
            )
        remote_job = ray.remote(num_cpus=cpus_per_job, max_retries=0)(_run_job)
        pending = list(todo)
        running: dict[Any, Job] = {}
        error: BaseException | None = None
        shown_at = 0.0
        try:
            done = set(done or ())
            while pending or running:
                while error is None and len(running) < parallel_jobs:
                    job = next_ready(pending, done)
                    if job is None:
                        break
                    pending.remove(job)
                    running[remote_job.remote(job, out / job.directory, episodes_per_target, False, targets)] = job
                if not running:
                    if pending and error is None:  # (a plan lists what a job needs: this is a bug)
                        raise RuntimeError(f"jobs {[j.name for j in pending]} need jobs that are neither done nor planned")
                    break
                # A timeout, so that Ctrl-C reaches this loop while the jobs run.
                ready, _ = ray.wait(list(running), num_returns=1, timeout=1.0)
                if time.monotonic() - shown_at > PROGRESS_EVERY_S:
                    show(jobs_progress(out, list(running.values())))
                    shown_at = time.monotonic()
                for ref in ready:
                    job = running.pop(ref)
                    try:
                        finished(job, ray.get(ref))
                        done.add(job.name)
                    except ray.exceptions.RayError as exc:
                        log.error("job %s failed: %s", job.name, exc)
                        error = error or exc
        except KeyboardInterrupt:
            # Ray's cancel raises KeyboardInterrupt inside each job, as Ctrl-C would in
            # a single run: a training run saves a checkpoint and stops.
            log.warning("interrupted: stopping %d running jobs; rerun the same command to continue", len(running))
            for ref in running:
                ray.cancel(ref)
            ray.wait(list(running), num_returns=len(running), timeout=CANCEL_WAIT_S)
            raise
        if error is not None:
            raise RuntimeError(f"an experiment job failed; rerun the same command to continue: {error}") from error
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
        if started_ray:
            ray.shutdown()
