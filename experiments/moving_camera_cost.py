"""How much of a trained agent's error comes from its moving camera (Table 1's gap to the Oracle).

For a trained run and its targets, on the same held-out episodes (every hand digest checked),
per target:

* ``agent``: the run's policy and predictor, as ``looking evaluate`` scores them;
* ``held``: the run's own predictor with the camera held still, for the whole episode, at the
  agent's typical end view for that target (the medoid of ``agent``'s end poses,
  :func:`looking.evaluation.baselines.agent_end_poses`);
* ``still``: a predictor trained only on still episodes at that view (one collection for every
  target's view, :mod:`looking.evaluation.still_rows`), scored there: the Oracle's agent-view row
  at a probe's budget (``--episodes``, ``--updates``; ``--no-still`` skips it).

The paired steps split the gap: ``agent - held`` is what the moving camera costs the same
predictor at the view the agent ends in; ``held - still`` is what the predictor's training data
cost it (the agent's replay, which moves, against still episodes at that view). Whether the
agent's camera is still where its end L is read: per episode, its camera-made image motion of
the target and its camera speed over the last frame pairs (:func:`late_motion`), and their rank
correlation across episodes with ``agent - held`` (``late_motion`` in the output).
``--spread`` adds a still predictor over the agent's own spread of end views (``spread``): each
of its still episodes draws its camera pose from the box of the agent's end poses for that
target (each joint's 10 % to 90 % quantile), or with ``--spread-from poses`` takes the agent's
end poses themselves in turn (a target whose end poses sit far apart, at two poles, has a box
that holds views the agent never ends in), trained as ``still`` is and scored, as ``still``
is, at the typical end view; ``held - spread`` and ``spread - still`` split ``held - still`` into
what is left beyond the views' spread and what the spread costs a still predictor.
``--against FILE`` pairs the agent with another run's agent from an earlier output of this
script on the same held-out episodes (a variant against its base, ``agent - against``; digests
checked, so the other run must have been scored with the same seed and episode count).

``--refit U [U ...]`` asks whether more updates close ``held - still``: the run's predictor, with
its optimizer's state, continues alone on the replay saved with the checkpoint (the policy is not
touched) for U updates, scored as ``held`` at each U; ``--refit-data all`` samples the whole
replay as training did, ``target`` only the episodes whose target is the one scored (one refit
per target), ``target-late`` only their second halves (from action 30 of 60 on, where the
camera has mostly arrived), ``policy`` fresh episodes of the wrist played by the run's evaluation
policy without exploration noise (``--refit-episodes`` per target, resets seeded apart from the
held-out ones): the agent's own views, as it takes them when it is scored (``--refit-sigma``:
with that much Gaussian noise on its actions instead, as a run with a smaller noise would play). ``--refit-agent``
also scores the policy itself, moving, with each refitted predictor (``NAME-agent``, paired
with ``agent``). Each refit is paired with ``held`` and ``still``. Writes the
per-episode end L, digests and poses with the tests to ``--out`` (JSON) and prints Markdown:

    python experiments/moving_camera_cost.py runs/cpu-paper-s11 --targets wrist_flexion wrist_deviation \\
        --episodes-per-target 24 --episodes 800 --updates 6000 --out cost.json
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import dataclasses
import json
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from looking.analysis.stats import paired_t, same_episodes
from looking.config import CAMBOT_RANGES
from looking.env.gym import LookAtEnv
from looking.evaluation.baselines import EVAL_SEED_OFFSET, agent_end_poses, recorded_pose
from looking.evaluation.metrics import EDGE_STEPS
from looking.evaluation.rollouts import acting_net, evaluate_learner, evaluation_policy, load_run, milestone_at
from looking.evaluation.still_rows import StillRow, train_still_rows
from looking.learner import Learner
from looking.replay import Replay
from looking.training.actor import Actor, run_episode
from looking.training.checkpoint import load_replay, write_atomic_text


def late_motion(rec: dict[str, Any], k: int, steps: int = EDGE_STEPS) -> tuple[float, float]:
    """Episode k's camera motion between the frames its end L reads (the last ``steps`` frame
    pairs): the mean camera-made image motion of the target, |uv_{t+1} - uv_t - o_t| with o_t
    its own motion (widest scale, image units; pairs with the target in view at t and t+1,
    NaN if none), and the mean camera speed in metres per step. A camera held still gives 0."""
    uv = np.asarray(rec["uv_track"][k], float)[-steps - 1 :]
    own = np.asarray(rec["own_motion"][k], float)[-steps:]
    seen = np.asarray(rec["visible"][k], bool)[-steps - 1 :]
    pos = np.asarray(rec["trajectories"][k], float)[-steps - 1 :]
    both = seen[:-1] & seen[1:]
    image = np.linalg.norm(uv[1:] - uv[:-1] - own, axis=1)[both]
    return (float(image.mean()) if len(image) else float("nan")), float(np.linalg.norm(pos[1:] - pos[:-1], axis=1).mean())


def _record(result: dict[str, Any], target: str) -> dict[str, Any]:
    rec = result["per_target"][target]
    motion = [late_motion(rec, k) for k in range(len(rec["end_L"]))]
    return {"end_L": rec["end_L"], "hand_digest": rec["hand_digest"],
            "late_image_motion": [m[0] for m in motion], "late_camera_speed": [m[1] for m in motion]}  # fmt: skip


def end_view_box(agent: dict[str, Any], target: str, low: float = 0.1, high: float = 0.9) -> tuple[tuple[float, float], ...]:
    """Per camera-bot joint (azimuth, elevation, distance, yaw), the ``low`` to ``high``
    quantiles of the agent's end poses for ``target``: reset ranges that hold the agent's
    typical end views (clipped to the bot's range; a zero-width range is widened by 1e-6 so
    that it stays a range)."""
    poses = np.asarray(agent["per_target"][target]["end_pose"], float)
    box = []
    for j, (lo, hi) in enumerate(CAMBOT_RANGES):
        a, b = (min(max(float(np.quantile(poses[:, j], q)), lo), hi) for q in (low, high))
        if b - a < 1e-6:
            a, b = max(lo, a - 1e-6), min(hi, b + 1e-6)
        box.append((a, b))
    return tuple(box)


def motion_link(rec: dict[str, Any]) -> dict[str, Any]:
    """Does the agent's late camera motion go with what the motion costs it? Across episodes,
    Spearman's rank correlation of ``agent - held`` (end L) with the agent's late image motion
    and with its late camera speed, and the agent's mean of each (episodes with the target in
    view at the end for the image motion)."""
    from scipy import stats

    gap = np.asarray(rec["agent"]["end_L"], float) - np.asarray(rec["held"]["end_L"], float)
    out: dict[str, Any] = {}
    for key in ("late_image_motion", "late_camera_speed"):
        x = np.asarray(rec["agent"][key], float)
        keep = np.isfinite(x)
        rho, p = stats.spearmanr(x[keep], gap[keep]) if keep.sum() >= 3 else (float("nan"), float("nan"))
        out[key] = {"agent_mean": float(x[keep].mean()) if keep.any() else None, "episodes": int(keep.sum()), "rho_with_gap": float(rho), "p": float(p)}
    return out


POLICY_SEED_OFFSET = 20_000  # ``--refit-data policy``'s resets: apart from the held-out episodes' (+10,000)


def saved_replay(cfg: Any, checkpoint: Path, frame_shape: tuple[int, ...]) -> Replay:
    """The replay saved with ``checkpoint`` (the run's last ``capacity`` transitions), sampled by
    a generator of its own (the run's seed + 3)."""
    path = checkpoint / "replay.npz"
    if not path.exists():
        raise SystemExit(f"--refit needs the replay saved with the checkpoint; {checkpoint} has none (milestones keep none: drop --milestone)")
    replay = Replay(cfg.replay.capacity, frame_shape, len(cfg.env.target_sensors), cfg.agent.n_step, seed=cfg.seed + 3)
    load_replay(replay, path)
    return replay


def target_episodes(replay: Replay, target: int, seed: int, second_half: bool = False) -> Replay:
    """A replay of ``replay``'s whole episodes whose target is ``target``, in their order (the
    ring's oldest episode, partly overwritten, is left out); ``second_half``: each one's windows
    from its middle action on only (kept from the frame before, as an episode of its own)."""
    n = replay.size
    episode, step = replay.episode[:n], replay.step[:n]
    ids, counts = np.unique(episode[(replay.target[:n] == target) & (episode >= 0)], return_counts=True)
    whole = ids[counts == counts.max()] if len(ids) else ids
    if not len(whole):
        raise SystemExit(f"the saved replay holds no episode of target {target}")
    keep = max(0, (int(counts.max()) - 1) // 2 - 1) if second_half else 0
    length = int(counts.max()) - keep
    sub = Replay(len(whole) * length, replay.frames.shape[1:], replay.sensors.shape[1], replay.n_step, seed=seed)
    for i in whole:
        slots = np.flatnonzero(episode == i)
        slots = slots[np.argsort(step[slots])][keep:]
        sub.add_episodes(replay.frames[slots][None], replay.sensors[slots][None], replay.actions[slots[:-1]][None], [target], int(replay.version[slots[0]]))
    return sub


def policy_episodes(cfg: Any, learner: Learner, target: int, episodes: int, seed: int, sigma: float = 0.0) -> Replay:
    """A replay of ``episodes`` episodes of ``target``, played by the run's evaluation policy
    from the environment's resets under ``seed``, without exploration noise (``sigma`` > 0:
    with Gaussian noise of that std on every action, drawn from a generator of ``seed``)."""
    env = LookAtEnv(cfg.env)
    net, acting = acting_net(learner, evaluation_policy(cfg))
    actor = Actor(net, len(cfg.env.target_sensors), sigma, np.random.default_rng(seed), policy=acting)
    replay = Replay(episodes * (cfg.env.steps_per_episode + 1), env.observation_space["image"].shape, len(cfg.env.target_sensors), cfg.agent.n_step, seed=seed)
    env.reset(seed=seed)
    with torch.no_grad():
        for _ in tqdm(range(episodes), desc=f"policy episodes of target {target}", unit="episode"):
            replay.add_episode(run_episode(env, actor, explore=sigma > 0, options={"target_index": target})[0])
    env.close()
    return replay


def refit_replay(data: str, cfg: Any, learner: Learner, replay: Replay | None, target: str, episodes: int, sigma: float = 0.0) -> Replay:
    """What a refit of ``data`` for ``target`` trains on (``all``: the saved replay itself;
    ``sigma``: the exploration noise of ``policy``'s episodes)."""
    if data == "all":
        return replay
    index = cfg.env.target_sensors.index(target)
    if data == "policy":
        return policy_episodes(cfg, learner, index, episodes, cfg.seed + POLICY_SEED_OFFSET + index, sigma)
    return target_episodes(replay, index, cfg.seed + 4, data == "target-late")


def refit(learner: Learner, replay: Replay, at: list[int], batch_size: int, label: str) -> dict[int, Learner]:
    """Copies of ``learner`` whose predictor has taken each of ``at`` more updates alone on
    ``replay`` (one continued fit, copied at each count)."""
    fit, out = copy.deepcopy(learner), {}
    # The predictor's random shift draws from torch's global generator: seeded per refit, so a
    # refit repeats (unseeded before 2026-12-24's last probe, whose two policy refits differ).
    torch.manual_seed(replay.rng.integers(2**31))
    for u in tqdm(range(1, max(at) + 1), desc=f"refit {label}", unit="upd", mininterval=2.0):
        fit.predictor_step(replay.sample(batch_size))
        if u in at:
            out[u] = copy.deepcopy(fit)
    return out


def moving_camera_cost(
    run_dir: str | Path,
    targets: tuple[str, ...] | None,
    episodes_per_target: int,
    still_episodes: int,
    still_updates: int,
    seed: int | None = None,
    state_dir: Path | None = None,
    milestone: int | None = None,
    refit_at: tuple[int, ...] = (),
    refit_data: tuple[str, ...] = ("all",),
    refit_episodes: int = 200,
    refit_agent: bool = False,
    against: dict[str, Any] | None = None,
    spread_updates: int = 0,
    spread: tuple[str, ...] | None = None,
    spread_from: str = "box",
    refit_sigma: float = 0.0,
) -> dict[str, Any]:
    """The three evaluations and their paired steps, per target (see the module's docstring).
    ``seed``: the held-out environment seed (default: the run's seed + 10,000, Table 1's);
    ``still_updates`` 0: no still-trained predictor; ``state_dir``: where its collection and fit
    are kept, so that an interrupted call continues (default: a temporary directory);
    ``milestone``: the run's milestone at or after that many env steps instead of its latest
    checkpoint; ``refit_at``, ``refit_data``, ``refit_episodes``, ``refit_agent``: the refits of
    the module's docstring; ``against``: an earlier result of this function whose agents are
    paired with this one's (``--against``); ``spread``: the targets given the still predictor
    over the agent's spread of end views (``--spread``; empty: every chosen target), fitted for
    ``still_updates`` updates, or ``spread_updates`` where no ``still`` is trained;
    ``spread_from``: its poses drawn from the ``box`` of the end poses, or the end ``poses``
    themselves in turn (``--spread-from``); ``refit_sigma``: the exploration noise's std of
    the ``policy`` refit's episodes (``--refit-sigma``; 0: noise-free)."""
    checkpoint = None if milestone is None else milestone_at(run_dir, milestone)
    cfg, learner, state, checkpoint, env = load_run(run_dir, checkpoint=checkpoint)
    frame_shape = env.observation_space["image"].shape
    env.close()
    chosen = tuple(targets or cfg.env.target_sensors)
    eval_seed = cfg.seed + EVAL_SEED_OFFSET if seed is None else seed
    if not refit_sigma >= 0.0:
        raise SystemExit(f"--refit-sigma {refit_sigma}: allowed >= 0")
    if spread_from not in ("box", "poses"):
        raise SystemExit(f"--spread-from {spread_from}: allowed box, poses")
    if spread is not None and set(spread) - set(chosen):
        raise SystemExit(f"--spread {' '.join(spread)}: only the evaluated targets ({', '.join(chosen)}) can be given")
    if against is not None:  # refused before any work, as far as the file tells
        missing = [t for t in chosen if t not in against.get("targets", {})]
        if missing or against.get("eval_seed") != eval_seed or against.get("episodes_per_target") != episodes_per_target:
            raise SystemExit(f"--against {against.get('run_dir')}: it must score {', '.join(chosen)} on {episodes_per_target} episodes per target "
                             f"at seed {eval_seed}; it has {', '.join(against.get('targets', {})) or 'no targets'}, "
                             f"{against.get('episodes_per_target')} at seed {against.get('eval_seed')}")  # fmt: skip
    # before any evaluation: a checkpoint without its replay fails here, not an hour in
    replay = saved_replay(cfg, checkpoint, frame_shape) if refit_at and set(refit_data) - {"policy"} else None
    # Each evaluation covers every chosen target, in the run's order, so that episode k of a
    # target is the same episode in all three (evaluate_policy pairs evaluations of the same
    # targets). The agent as `looking evaluate` scores it: the run's evaluation policy.
    agent = evaluate_learner(cfg, learner, evaluation_policy(cfg), episodes_per_target, eval_seed, targets=chosen, progress=True)
    poses = agent_end_poses(agent, chosen)
    rows: dict[str, Any] = {t: {"pose": list(poses[t]), "agent": _record(agent, t)} for t in chosen}
    held_cfgs = {t: dataclasses.replace(cfg, env=cfg.env.replace(camera_pose=poses[t])) for t in chosen}

    def at_end_view(t: str, fitted: Learner) -> dict[str, Any]:
        """``fitted``'s predictor scored with the camera held still at target t's end view."""
        return _record(evaluate_learner(held_cfgs[t], fitted, "zero", episodes_per_target, eval_seed, targets=chosen, progress=True), t)

    def kept(name: str) -> Any:
        """Where a still fit keeps its collection: under ``state_dir``, or a temporary directory."""
        return tempfile.TemporaryDirectory(prefix="moving-camera-cost-") if state_dir is None else contextlib.nullcontext(state_dir / name if name else state_dir)

    for t in chosen:
        rows[t]["held"] = at_end_view(t, learner)
    if still_updates:
        still = [StillRow(f"agent-{t}", poses[t]) for t in chosen]
        with kept("") as directory:
            learners = train_still_rows(cfg, still, still_episodes, still_updates, cfg.seed, Path(directory), progress=True)
        for t, row in zip(chosen, still):
            row_cfg = dataclasses.replace(row.config(cfg), seed=cfg.seed)
            rows[t]["still"] = _record(evaluate_learner(row_cfg, learners[row.name], "zero", episodes_per_target, eval_seed, targets=chosen), t)
    for t in (spread or chosen) if spread is not None else ():
        # one collection per target: its still views are drawn from that target's box, or are its end poses in turn
        if spread_from == "box":
            box = end_view_box(agent, t)
            rows[t]["spread_box"] = [list(r) for r in box]
            spread_cfg = dataclasses.replace(cfg, env=cfg.env.replace(reset_azimuth=box[0], reset_elevation=box[1], reset_distance=box[2], reset_yaw=box[3]))
            row = StillRow(f"spread-{t}")
        else:
            ends = tuple(recorded_pose(p) for p in agent["per_target"][t]["end_pose"])
            rows[t]["spread_poses"] = [list(p) for p in ends]
            spread_cfg, row = cfg, StillRow(f"spread-poses-{t}", poses=ends)
        with kept(row.name) as directory:
            fitted = train_still_rows(spread_cfg, [row], still_episodes, still_updates or spread_updates, cfg.seed, Path(directory), progress=True)
        rows[t]["spread"] = at_end_view(t, fitted[row.name])
    refits = [f"refit-{d}-{u}" for d in refit_data for u in sorted(refit_at)]
    for data in refit_data if refit_at else ():
        # ``all``: one fit serves every target; otherwise one fit per target, on its own data
        fitted_for = chosen[:1] if data == "all" else chosen
        fits = {t: refit(learner, refit_replay(data, cfg, learner, replay, t, refit_episodes, refit_sigma), list(refit_at), cfg.replay.batch_size, t) for t in fitted_for}
        for t in chosen:
            for u, fit in fits[t if t in fits else chosen[0]].items():
                rows[t][f"refit-{data}-{u}"] = at_end_view(t, fit)
        if refit_agent:  # the policy, which the refit did not touch, scored moving by each refitted predictor: once per fit
            for ft, by_u in fits.items():
                for u, fit in by_u.items():
                    moving = evaluate_learner(cfg, fit, evaluation_policy(cfg), episodes_per_target, eval_seed, targets=chosen, progress=True)
                    for t in chosen if data == "all" else (ft,):
                        rows[t][f"refit-{data}-{u}-agent"] = _record(moving, t)
    if against is not None:
        for t in chosen:
            rows[t]["against"] = {**against["targets"][t]["agent"], "run_dir": against["run_dir"]}
            if not same_episodes(rows[t]["agent"]["hand_digest"], rows[t]["against"]["hand_digest"]):
                raise SystemExit(f"{t}: the episodes of --against {against['run_dir']} differ from this run's (hand digests); score both with the same --seed")
    steps: dict[str, Any] = {}
    for t, rec in rows.items():
        names = [n for n in ("agent", "held", "still") if n in rec]
        pairs = list(zip(names, names[1:])) + [(a, r) for r in refits for a in ("held", "still") if a in rec]
        pairs += [("agent", f"{r}-agent") for r in refits if f"{r}-agent" in rec]
        pairs += [("agent", "against")] if "against" in rec else []
        pairs += [(a, b) for a, b in (("held", "spread"), ("spread", "still")) if a in rec and b in rec]
        for a, b in pairs:
            if not same_episodes(rec[a]["hand_digest"], rec[b]["hand_digest"]):
                raise SystemExit(f"{t}: {a} and {b} did not see the same episodes (a bug: the hand does not depend on the camera)")
            steps[f"{t}: {a} - {b}"] = paired_t(rec[a]["end_L"], rec[b]["end_L"])
    motion = {t: motion_link(rec) for t, rec in rows.items()}
    return {
        "run_dir": str(run_dir),
        "preset": cfg.preset,
        "seed": cfg.seed,
        "checkpoint": checkpoint.name,
        "env_steps": int(state["env_steps"]),
        "eval_seed": eval_seed,
        "episodes_per_target": episodes_per_target,
        "still_budget": {"episodes": still_episodes, "updates": still_updates} if still_updates else None,
        "spread_from": spread_from if spread is not None else None,
        "refit_sigma": refit_sigma if "policy" in refit_data and refit_at else None,
        "refits": refits,
        "targets": rows,
        "steps": steps,
        "late_motion": motion,
    }


def markdown(result: dict[str, Any]) -> str:
    """Per target: the pose, each evaluation's mean end L, then the paired steps."""
    refits = result.get("refits", [])
    names = ["agent", "held", "still", *refits, *(["spread"] if any("spread" in r for r in result["targets"].values()) else [])]
    lines = ["| target | end view (az, el, dist, yaw) | agent | held (its predictor, still) | still-trained |" + "".join(f" {r} |" for r in names[3:])]
    lines.append("|---" * (2 + len(names)) + "|")
    for t, rec in result["targets"].items():
        mean = {n: f"{sum(rec[n]['end_L']) / len(rec[n]['end_L']):.3f}" if n in rec else "-" for n in names}
        pose = ", ".join(f"{x:.2f}" for x in rec["pose"])
        lines.append(f"| {t} | ({pose}) | " + " | ".join(mean[n] for n in names) + " |")
    lines.append("")
    lines += [f"- {key}: {test['mean_diff']:+.3f} ± {test['se']:.3f} (p = {test['p']:.2g}, n = {test['n']})" for key, test in result["steps"].items()]
    for t, m in result.get("late_motion", {}).items():
        im, sp = m["late_image_motion"], m["late_camera_speed"]
        lines.append(f"- {t}: agent's late camera motion: image {im['agent_mean'] or float('nan'):.4f}/step (rho with agent - held {im['rho_with_gap']:+.2f}, "
                     f"p = {im['p']:.2g}, n = {im['episodes']}), camera {sp['agent_mean']:.4f} m/step (rho {sp['rho_with_gap']:+.2f}, p = {sp['p']:.2g})")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--targets", nargs="+", default=None, help="evaluate only these targets (default: all of the run's)")
    ap.add_argument("--episodes-per-target", type=int, default=24)
    ap.add_argument("--seed", type=int, default=None, help="held-out environment seed (default: the run's seed + 10,000)")
    ap.add_argument("--milestone", type=int, default=None, help="the run's milestone at or after this many env steps (default: its latest checkpoint)")
    ap.add_argument("--episodes", type=int, default=800, help="still episodes of the still-trained predictor (one collection for all targets' views)")
    ap.add_argument("--updates", type=int, default=6000, help="its predictor updates")
    ap.add_argument("--no-still", action="store_true", help="skip the still-trained predictor (agent - held only)")
    ap.add_argument("--refit", type=int, nargs="+", default=[], metavar="U", help="continue the run's predictor alone on its saved replay and score it held still after each U updates")
    ap.add_argument("--refit-data", nargs="+", choices=("all", "target", "target-late", "policy"), default=["all"],
                    help="refit on the whole replay, only on each scored target's episodes, only on their second halves, or on fresh noise-free episodes of the policy")
    ap.add_argument("--refit-agent", action="store_true", help="also score the run's policy, moving as it does, with each refitted predictor (paired with agent)")
    ap.add_argument("--refit-episodes", type=int, default=200, help="--refit-data policy: episodes per target")
    ap.add_argument("--refit-sigma", type=float, default=0.0, help="--refit-data policy: the std of Gaussian exploration noise on its episodes' actions (0: noise-free)")
    ap.add_argument("--spread", nargs="*", default=None, metavar="TARGET",
                    help="also a still predictor over the agent's spread of end views, for these targets (none named: every evaluated target); --episodes and --updates as the still predictor's")
    ap.add_argument("--spread-from", choices=("box", "poses"), default="box",
                    help="--spread's poses: drawn from the box of the agent's end poses (each joint's 10 %% to 90 %% quantile), or those end poses themselves in turn")
    ap.add_argument("--against", type=Path, default=None, metavar="FILE", help="an earlier --out of this script for another run: pair its agent with this one's (agent - against)")
    ap.add_argument("--state-dir", type=Path, default=None, help="keep its collection and fit here, so that an interrupted call resumes; removed once --out is written")
    ap.add_argument("--out", type=Path, default=None, help="JSON with the per-episode values and the tests")
    args = ap.parse_args(argv)
    if not (args.run_dir / "config.json").exists():
        raise SystemExit(f"{args.run_dir} is not a run directory (no config.json)")
    against = None
    if args.against is not None:
        try:
            against = json.loads(args.against.read_text())
        except (OSError, ValueError) as e:
            raise SystemExit(f"--against {args.against}: cannot read it as this script's JSON ({e})") from None
    result = moving_camera_cost(
        args.run_dir, tuple(args.targets) if args.targets else None, args.episodes_per_target, args.episodes, 0 if args.no_still else args.updates,
        args.seed, args.state_dir, args.milestone, tuple(args.refit), tuple(args.refit_data),
        args.refit_episodes, args.refit_agent, against, spread_updates=args.updates, spread=None if args.spread is None else tuple(args.spread),
        spread_from=args.spread_from,
        refit_sigma=args.refit_sigma,
    )
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        write_atomic_text(args.out, json.dumps(result))
        if args.state_dir is not None:
            shutil.rmtree(args.state_dir, ignore_errors=True)
    sys.stdout.write(markdown(result))


if __name__ == "__main__":
    main()
