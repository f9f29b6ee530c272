"""Tracking, the paper's open question (section 5): does the policy keep the target framed
while the target moves, and does the camera follow it?

Read from evaluation records (:func:`looking.evaluation.rollouts.evaluate_policy`) that keep,
per episode, the target's widest-scale image position at every step (``uv_track``, (T+1, 2),
u right and v down in [-1, 1]) and its *own* image motion at every step (``own_motion``,
(T, 2)): where the target would be at t+1 seen from the camera of t, minus where it was at t.
Own motion is what the target's movement alone does to the image; the rest of the image motion
is the camera's doing. Per target, over each episode's second half:

- **framing point**: the median image position of the target over all the policy's episodes
  (steps with the target in view), the point where the policy frames it;
- **framing error**: per episode, the mean distance of the target from that point (image
  units: 1 is half the image's width); paired between agent and random-action policy on the
  same episodes (the same hand motion: hand digests are checked);
- **spread**: per episode, the standard deviation of the target's image position about its
  episode mean, averaged over u and v;
- **follow gain** g: per episode, the least-squares fit through the origin of the image motion
  Δuv_t = uv_{t+1} − uv_t on the own motion o_t, Δuv ≈ (1 − g) o. A still camera has g = 0; a
  camera that cancels the target's motion, keeping it where it was, has g = 1. Measured only
  in episodes whose target moves by itself (own motion of at least :data:`MIN_OWN_MOTION` per
  step, RMS): of a target that hardly moves, g is a ratio of noise (the hand's wrist joints sit
  on its fixed forearm: own motion 0.000 to 0.003 per step on ``cpu-demo`` seed 54, gains
  from −6 to 33);
- **error against own speed**: the framing error at t+1 against the own speed |o_t|, binned at
  the speed terciles of the two policies together, with the slope of a line through them: if
  the camera follows, the error grows less with speed than the random policy's.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from looking.analysis.stats import paired_t, same_episodes
from looking.errors import InputError

#: The per-episode fields the tracking analysis reads from an evaluation record.
TRACKING_INPUTS = ("uv_track", "own_motion", "visible", "hand_digest")

#: The least own motion (RMS per step over an episode's in-view second half, image units: a
#: tenth of a pixel at 21 px) at which an episode's follow gain is measured.
MIN_OWN_MOTION = 0.01


def _second_half(rec: dict[str, Any], k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Episode k's second half: uv (H+1, 2) from step T/2 on, own motion (H, 2) between those
    steps, and whether the target is in view at each of those steps (H+1,)."""
    uv = np.asarray(rec["uv_track"][k], float)
    own = np.asarray(rec["own_motion"][k], float)
    seen = np.asarray(rec["visible"][k], bool)
    half = (len(uv) - 1) // 2
    return uv[half:], own[half:], seen[half:]


def _policy_tracking(rec: dict[str, Any], min_steps: int) -> dict[str, Any]:
    episodes = len(rec["uv_track"])
    halves = [_second_half(rec, k) for k in range(episodes)]
    in_view = [uv[seen] for uv, _, seen in halves]
    pooled = np.concatenate([u for u in in_view if len(u)]) if any(len(u) for u in in_view) else np.zeros((0, 2))
    point = np.median(pooled, axis=0) if len(pooled) else np.array([np.nan, np.nan])
    error = np.full(episodes, np.nan)
    spread = np.full(episodes, np.nan)
    gain = np.full(episodes, np.nan)
    speed_err: list[tuple[float, float]] = []
    for k, (uv, own, seen) in enumerate(halves):
        if seen.sum() >= min_steps:
            error[k] = float(np.linalg.norm(uv[seen] - point, axis=1).mean())
            spread[k] = float(uv[seen].std(axis=0).mean())
        both = seen[:-1] & seen[1:]  # steps t with the target in view at t and t+1
        if both.sum() >= min_steps:
            o, d = own[both], (uv[1:] - uv[:-1])[both]
            denom = float((o * o).sum())
            if denom > 0 and np.sqrt(denom / len(o)) >= MIN_OWN_MOTION:
                gain[k] = 1.0 - float((d * o).sum()) / denom
            for speed, after in zip(np.linalg.norm(o, axis=1), uv[1:][both]):
                speed_err.append((float(speed), float(np.linalg.norm(after - point))))
    return {
        "framing_point": point.tolist(),
        "error": error,
        "spread": spread,
        "gain": gain,
        "in_view_second_half": float(np.mean([seen.mean() for _, _, seen in halves])),
        "speed_error": np.array(speed_err).reshape(-1, 2),
    }


def _by_speed(pairs: np.ndarray, edges: np.ndarray) -> dict[str, Any]:
    """Mean framing error per own-speed bin, and the slope of error against speed."""
    if len(pairs) < 3:
        return {"bins": [], "slope": None}
    which = np.digitize(pairs[:, 0], edges[1:-1])
    bins = []
    for b in range(len(edges) - 1):
        sel = which == b
        bins.append({"speed": [float(edges[b]), float(edges[b + 1])], "steps": int(sel.sum()), "error": float(pairs[sel, 1].mean()) if sel.any() else None})
    slope = float(np.polyfit(pairs[:, 0], pairs[:, 1], 1)[0]) if np.ptp(pairs[:, 0]) > 0 else None
    return {"bins": bins, "slope": slope}


def _paired(a: np.ndarray, b: np.ndarray, why: str = "with the target in view") -> dict[str, Any]:
    keep = np.isfinite(a) & np.isfinite(b)
    if keep.sum() < 3:
        return {"pairs": int(keep.sum()), "reason": f"fewer than 3 episodes {why} in both"}
    return {"pairs": int(keep.sum()), **paired_t(a[keep], b[keep])}


def tracking(agent: dict[str, Any], random: dict[str, Any], alpha: float = 0.05, min_steps: int = 3) -> dict[str, Any]:
    """Tracking of one target, the agent against the random-action policy on the same episodes
    (see the module). The test: the agent's per-episode framing error is smaller (paired t,
    two-sided, p < ``alpha``); its follow gain is compared the same way. Episodes with fewer
    than ``min_steps`` second-half steps in view are left out of a pair."""
    missing = [k for k in TRACKING_INPUTS if k not in agent or k not in random]
    if missing:
        return {"holds": False, "reason": f"the evaluations do not record {', '.join(missing)} (evaluate again with this version)"}
    if not same_episodes(agent["hand_digest"], random["hand_digest"]):
        raise InputError("tracking: the agent's and the random policy's episodes differ (hand digests); evaluate both with the same --seed")
    a, r = _policy_tracking(agent, min_steps), _policy_tracking(random, min_steps)
    speeds = np.concatenate([a["speed_error"][:, 0], r["speed_error"][:, 0]])
    edges = np.quantile(speeds, [0, 1 / 3, 2 / 3, 1]) if len(speeds) >= 3 else np.array([0.0, 1.0])
    error_test = _paired(a["error"], r["error"])
    gain_test = _paired(a["gain"], r["gain"], f"with the target in view and moving by itself (own motion >= {MIN_OWN_MOTION} per step)")
    out = {
        "framing_point": {"agent": a["framing_point"], "random_policy": r["framing_point"]},
        "in_view_second_half": {"agent": a["in_view_second_half"], "random_policy": r["in_view_second_half"]},
        "framing_error": {"agent": float(np.nanmean(a["error"])) if np.isfinite(a["error"]).any() else None,
                          "random_policy": float(np.nanmean(r["error"])) if np.isfinite(r["error"]).any() else None,
                          "test": error_test},
        "spread": {"agent": float(np.nanmean(a["spread"])) if np.isfinite(a["spread"]).any() else None,
                   "random_policy": float(np.nanmean(r["spread"])) if np.isfinite(r["spread"]).any() else None},
        "follow_gain": {"agent": float(np.nanmean(a["gain"])) if np.isfinite(a["gain"]).any() else None,
                        "random_policy": float(np.nanmean(r["gain"])) if np.isfinite(r["gain"]).any() else None,
                        "test": gain_test},
        "error_by_own_speed": {"agent": _by_speed(a["speed_error"], edges), "random_policy": _by_speed(r["speed_error"], edges)},
    }  # fmt: skip
    out["holds"] = bool("p" in error_test and error_test["mean_diff"] < 0 and error_test["p"] < alpha)
    out["follows"] = bool("p" in gain_test and gain_test["mean_diff"] > 0 and gain_test["p"] < alpha)
    return out


def run_tracking(results: dict[str, dict[str, Any]], alpha: float = 0.05) -> dict[str, Any]:
    """:func:`tracking` for every target of an agent's evaluation against the random-action
    policy's (``results`` maps ``agent`` and ``random_policy`` to evaluation results), with
    each role's :data:`TRACKING_INPUTS` kept as ``inputs`` so that a reader can recompute it."""
    agent, random = results["agent"]["per_target"], results["random_policy"]["per_target"]
    out: dict[str, Any] = {"per_target": {name: tracking(agent[name], random[name], alpha) for name in agent}}
    out["inputs"] = {
        role: {name: {k: rec[k] for k in TRACKING_INPUTS if k in rec} for name, rec in results[role]["per_target"].items()}
        for role in ("agent", "random_policy")
    }
    return out


def tracking_markdown(t: dict[str, Any], title: str) -> list[str]:
    """Lines of a markdown section for :func:`run_tracking`."""
    lines = [f"## {title}", "", "Second half of each episode, widest scale, image units (1 = half the image); agent against the random-action policy on the same episodes.", ""]
    lines += [
        "| target | framing error agent / random (paired p) | spread agent / random | follow gain agent / random (paired p) | error-vs-own-speed slope agent / random | holds it framed (follows) |",
        "|---|---|---|---|---|---|",
    ]
    notes = []

    def num(x: Any) -> str:
        return "n/a" if x is None else f"{x:.3f}"

    for name, e in t["per_target"].items():
        if "reason" in e:
            lines.append(f"| {name} | {e['reason']} | | | | no |")
            continue
        fe, sp, fg, bs = e["framing_error"], e["spread"], e["follow_gain"], e["error_by_own_speed"]
        pe = f"{e['framing_error']['test']['p']:.2g}" if "p" in fe["test"] else "n/a"
        pg = f"{e['follow_gain']['test']['p']:.2g}" if "p" in fg["test"] else "n/a"
        lines.append(
            f"| {name} | {num(fe['agent'])} / {num(fe['random_policy'])} ({pe}) | {num(sp['agent'])} / {num(sp['random_policy'])} | "
            f"{num(fg['agent'])} / {num(fg['random_policy'])} ({pg}) | {num(bs['agent']['slope'])} / {num(bs['random_policy']['slope'])} | "
            f"{'yes' if e['holds'] else 'no'}{', follows' if e['follows'] else ''} |"
        )
        if "reason" in fg["test"]:
            notes.append(f"- {name}: follow gain not tested: {fg['test']['reason']}.")
    return lines + [""] + (notes + [""] if notes else [])


def tracking_figure(agent: dict[str, Any], random: dict[str, Any], path: Any, title: str, episode: int | None = None) -> Any:
    """The target's image track over one episode, agent beside random (the same episode):
    its widest-scale position at every step, coloured by time, the steps out of view left
    out, and each policy's framing point. ``episode``: default the first whose second half
    the agent sees most of."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from looking.errors import make_parent

    if episode is None:
        seen = [np.mean(np.asarray(v, bool)[len(v) // 2 :]) for v in agent["visible"]]
        episode = int(np.argmax(seen))
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.8), sharex=True, sharey=True, constrained_layout=True)
    for ax, (label, rec) in zip(axes, (("agent", agent), ("random actions", random))):
        uv = np.asarray(rec["uv_track"][episode], float)
        seen = np.asarray(rec["visible"][episode], bool)
        steps = np.arange(len(uv))
        ax.plot(uv[seen, 0], uv[seen, 1], color="0.8", lw=0.8, zorder=1)
        sc = ax.scatter(uv[seen, 0], uv[seen, 1], c=steps[seen], cmap="viridis", s=18, vmin=0, vmax=len(uv) - 1, zorder=2)
        point = _policy_tracking(rec, 3)["framing_point"]
        ax.plot(*point, marker="+", color="red", ms=14, mew=2, zorder=3, label="framing point")
        ax.add_patch(plt.Rectangle((-1, -1), 2, 2, fill=False, ec="k", lw=1))
        ax.set_xlim(-1.6, 1.6)
        ax.set_ylim(1.6, -1.6)  # v down, as in the image
        ax.set_aspect("equal")
        ax.set_title(f"{label} ({int(seen.sum())}/{len(uv)} steps in view)", fontsize=10)
        ax.set_xlabel("u (image)")
    axes[0].set_ylabel("v (image)")
    axes[0].legend(loc="lower left", fontsize=8)
    fig.colorbar(sc, ax=axes, label="step", shrink=0.8)
    fig.suptitle(f"{title}, episode {episode}")
    out = make_parent(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
