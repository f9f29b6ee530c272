"""The report of ``looking experiment demo``: is learning to look observed, by paired tests?

For each training seed K the experiment directory holds ``ours-sK`` (the method), ``random-sK``
(the Random baseline: the same run with policy and critic learning rates 0) and ``blind-sK``
(the Blind baseline). Every evaluation of seed K uses the same environment seed and the same
episode count, so episode k of a target shows the same hand motion in every file: the tests
are paired (checked through the episodes' ``hand_digest`` and the camera's reset position).

What counts as observed, per seed and per target (issue "Learning to look, observed"):

1. the trained policy's improvement of L over an episode (figure 4a) is larger than the
   random-action policy's and the still camera's, both with the run's own predictor, by a
   paired t-test (two-sided p < ``alpha``, mean difference positive);
2. its end-of-episode L is below the Random baseline's and Blind's (mean over the paired
   episodes; the paired test is reported too).

L is the paper's unit, the distributional TD loss value (a cross-entropy, nats).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from looking.analysis.stats import paired_t, same_episodes
from looking.errors import MissingInput
from looking.training.checkpoint import write_atomic_text

#: Evaluation files of a demo seed, by role: (job directory prefix, file under its eval/).
ROLES: dict[str, tuple[str, str]] = {
    "agent": ("ours", "agent.json"),
    "random_policy": ("ours", "random.json"),
    "still_camera": ("ours", "zero.json"),
    "random_baseline": ("random", "agent.json"),
    "blind": ("blind", "agent.json"),
}


#: Evaluations a demo seed may also hold: the swapped-target test's (section 4.6) and, for a
#: run with the occluding board, its agent on the same episodes with the board hidden (4.7).
OPTIONAL_ROLES: dict[str, tuple[str, str]] = {"swapped": ("ours", "swapped.json"), "hidden": ("ours", "agent-hidden.json")}


#: Roles of the baselines' own runs, absent from a demo run with ``--no-baselines``.
BASELINE_ROLES = ("random_baseline", "blind")


def load_seed(out: Path, seed: int) -> dict[str, dict[str, Any]]:
    """The five evaluation results of seed ``seed`` under ``out``, by role (see :data:`ROLES`),
    and those of :data:`OPTIONAL_ROLES` that exist. A baseline whose run directory does not
    exist at all (``--no-baselines``) is left out."""
    results = {}
    for role, (prefix, name) in ROLES.items():
        path = Path(out) / f"{prefix}-s{seed}" / "eval" / name
        if role in BASELINE_ROLES and not path.parent.parent.exists():
            continue
        if not path.exists():
            raise MissingInput(f"{path} is missing: run looking experiment demo (it continues where it stopped)")
        results[role] = json.loads(path.read_text())
    for role, (prefix, name) in OPTIONAL_ROLES.items():
        path = Path(out) / f"{prefix}-s{seed}" / "eval" / name
        if path.exists():
            results[role] = json.loads(path.read_text())
    return results


def check_paired(results: dict[str, dict[str, Any]]) -> bool:
    """Whether every result played the same episodes: every hand digest equal, and
    the same reset camera position wherever the reset pose is random (all but Blind)."""
    targets = list(results["agent"]["per_target"])
    for name in targets:
        recs = {role: r["per_target"][name] for role, r in results.items()}
        n = len(recs["agent"]["end_L"])
        if any(len(rec["end_L"]) != n for rec in recs.values()):
            return False
        digests = [rec.get("hand_digest") for rec in recs.values()]
        if any(d is None or not same_episodes(d, digests[0]) for d in digests):
            return False
        starts = [np.asarray([t[0] for t in rec["trajectories"]]) for role, rec in recs.items() if role != "blind"]
        if any(not np.allclose(s, starts[0], atol=1e-3) for s in starts[1:]):
            return False
    return True


def analyse_seed(results: dict[str, dict[str, Any]], alpha: float = 0.05, targets: tuple[str, ...] | None = None) -> dict[str, Any]:
    """Per target: means, the paired tests of the criteria and whether each holds; the seed
    is ``observed`` when every target in ``targets`` (default: every target) is."""
    per_target: dict[str, Any] = {}
    for name in results["agent"]["per_target"]:
        rec = {role: r["per_target"][name] for role, r in results.items()}
        imp = {role: rec[role]["improvement"] for role in ("agent", "random_policy", "still_camera")}
        end = {role: rec[role]["end_L"] for role in ("agent", *BASELINE_ROLES) if role in rec}
        tests = {
            "improvement_vs_random_policy": paired_t(imp["agent"], imp["random_policy"]),
            "improvement_vs_still_camera": paired_t(imp["agent"], imp["still_camera"]),
        }
        for role in BASELINE_ROLES:
            if role in end:
                tests[f"end_L_vs_{role}"] = paired_t(end["agent"], end[role])

        def significantly_larger(test: dict[str, float]) -> bool:
            return test["mean_diff"] > 0 and test["p"] < alpha

        checks = {
            "improvement_beats_random_policy": significantly_larger(tests["improvement_vs_random_policy"]),
            "improvement_beats_still_camera": significantly_larger(tests["improvement_vs_still_camera"]),
        }
        for role in BASELINE_ROLES:
            if role in end:
                checks[f"end_L_below_{role}"] = tests[f"end_L_vs_{role}"]["mean_diff"] < 0
        per_target[name] = {
            "improvement": {role: float(np.mean(v)) for role, v in imp.items()},
            "end_L": {role: float(np.mean(v)) for role, v in end.items()},
            "end_KL": {role: float(np.mean(rec[role]["end_KL"])) for role in end if "end_KL" in rec[role]},
            "tests": tests,
            "checks": checks,
            "observed": all(checks.values()),
        }
    from looking.analysis.behaviours import run_behaviours
    from looking.analysis.tracking import run_tracking

    camera = results["agent"].get("config", {}).get("env", {}).get("camera", {})
    fovea_u = float(camera["fovea_offset"]) if camera.get("kind") == "foveal" else None
    return {
        "per_target": per_target,
        "behaviours": run_behaviours(results, fovea_u=fovea_u, alpha=alpha),
        "tracking": run_tracking(results, alpha=alpha),
        "paired": check_paired(results),
        "env_steps": results["agent"].get("env_steps"),
        "updates": results["agent"].get("updates"),
        "observed": all(t["observed"] for name, t in per_target.items() if targets is None or name in targets),
        "judged_targets": list(targets) if targets else list(per_target),
    }


def _load_effect(run: Path, policy: str = "agent") -> dict[str, Any] | None:
    """A run's time to effect (``looking time-to-effect``) with its own policy or (``ema``) its
    weight average, as env steps and wall seconds: the first passing point, and the first from
    which every later point passes (``stable_*``)."""
    from looking.analysis.effect import effect_summary_path, stable_of

    path = effect_summary_path(run, policy)
    if not path.exists():
        return None
    data = json.loads(path.read_text())
    first, stable = data["first_passing"], stable_of(data)
    return {
        "env_steps": first and first["env_steps"],
        "wall_s": first and first["wall_s"],
        "stable_env_steps": stable and stable["env_steps"],
        "stable_wall_s": stable and stable["wall_s"],
        "points": len(data["points"]),
        "seed": data["seed"],
    }


def _fmt_test(t: dict[str, float]) -> str:
    return f"{t['mean_diff']:+.3f} ± {t['se']:.3f} (p = {t['p']:.2g})"


def _yes(entry: dict[str, Any]) -> str:
    return "yes" if entry.get("holds") else ("no: " + entry["reason"] if "reason" in entry else "no")


def _mean_steps(steps: dict[str, Any]) -> str:
    """``agent / random`` mean steps of a behaviour's ``steps_to_*`` entry (``-``: never)."""
    return " / ".join("-" if steps[k]["mean_steps"] is None else f"{steps[k]['mean_steps']:.1f}" for k in ("agent", "random_policy"))


def _sidestepping_line(st: dict[str, Any]) -> str:
    return (
        f"{st['start_behind_board']} of {st['episodes']} episodes start with the target behind it; "
        f"{st['end_seen']['agent']:.2f} / {st['end_seen']['random_policy']:.2f} (agent / random) end with it seen "
        f"(McNemar p = {st['p']:.2g}); steps until first seen {_mean_steps(st['steps_to_seen'])}: "
    )


def _detour_line(bd: dict[str, Any]) -> str:
    sep, length = bd["end_separation_m"], bd["path_length_m"]
    return (
        f"on the same episodes with the board hidden, the paths end {sep['start_behind']:.3f} m apart where the target "
        f"starts behind it, {sep['others']:.3f} m elsewhere (Mann-Whitney p = {sep['p']:.2g}); path {length['board']:.2f} m "
        f"with it, {length['hidden']:.2f} m without (paired p = {length['p']:.2g}); end seen "
        f"{bd['end_seen']['board']:.2f} / {bd['end_seen']['hidden']:.2f}: "
    )


#: The occluder's lines of the behaviours section: (key, title, a key present when measured, its text).
_BOARD_LINES = (
    ("sidestepping", "Sidestepping the board", "end_seen", _sidestepping_line),
    ("board_detour", "The board moves the path", "end_separation_m", _detour_line),
)


def behaviours_markdown(b: dict[str, Any], title: str) -> list[str]:
    """Lines of a markdown section for :func:`looking.analysis.behaviours.run_behaviours`."""
    lines = [
        f"### {title}",
        "",
        "Agent against the random-action policy on the same episodes. Finding the hand: episodes starting with the target "
        "out of the widest scale, the fraction ending with it in view (McNemar's exact test) and the mean steps until it "
        "is first in view. Framing: the 95 % box of the target's end position (u, v in [-1, 1]) and the mean distance "
        "from the policy's median end position (one-sided Mann-Whitney U). Swapped: end L with the episode's own one-hot "
        "against the next target's (paired t-test).",
        "",
        "| target | start out of view | end in view: agent / random | p | steps to view: agent / random "
        "| 95 % box u x v: agent / random | spread: agent / random (p) | swapped - own end L | holds: find / frame / swapped |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, t in b["per_target"].items():
        f, fr = t["finding_the_hand"], t["framing"]
        if "end_in_view" in f:
            ends = f"{f['end_in_view']['agent']:.2f} / {f['end_in_view']['random_policy']:.2f}"
            steps = _mean_steps(f["steps_to_view"])
            p, start = f"{f['p']:.2g}", f"{f['start_out_of_view']} of {f['episodes']}"
        else:
            ends = steps = p = "-"
            start = f"{f['start_out_of_view']} of {f['episodes']}" if "episodes" in f else "-"
        if "box95" in fr:
            box = " / ".join(
                f"{np.diff(fr['box95'][k]['u'])[0]:.2f} x {np.diff(fr['box95'][k]['v'])[0]:.2f}" for k in ("agent", "random_policy")
            )
            spread = f"{fr['spread']['agent']:.3f} / {fr['spread']['random_policy']:.3f} ({fr['spread']['p']:.2g})"
        else:
            box = spread = "-"
        sw = t.get("swapped_target")
        swapped = _fmt_test(sw["test"]) if sw else "-"
        lines.append(
            f"| {name} | {start} | {ends} | {p} | {steps} | {box} | {spread} | {swapped} "
            f"| {_yes(f)} / {_yes(fr)} / {_yes(sw) if sw else '-'} |"
        )
    for key, title, measured, line in _BOARD_LINES:
        for name, t in b["per_target"].items():
            if key in t:
                lines += ["", f"{title}, {name}: " + (line(t[key]) if measured in t[key] else "") + f"holds: {_yes(t[key])}."]
    for pair, v in b["viewpoints"].items():
        if "mean_pos" not in v:
            lines += ["", f"Viewpoints, {pair}: {_yes(v)}."]
            continue
        lines += [
            "",
            f"Viewpoints, {pair}: mean end camera positions {np.round(v['mean_pos'][0], 3).tolist()} and "
            f"{np.round(v['mean_pos'][1], 3).tolist()} (spread {v['spread_m'][0]:.3f} and {v['spread_m'][1]:.3f} m); "
            f"energy distance {v['energy_distance']:.4f}, permutation p = {v['p']:.3g}: differ: {_yes(v)}.",
        ]
    return lines + [""]


def demo_markdown(analysis: dict[str, Any]) -> str:
    """The short report: per seed and target, the numbers and the paired tests."""
    lines = [
        "# Learning to look, observed?",
        "",
        f"Preset `{analysis['preset']}`, {analysis['episodes_per_target']} paired noise-free evaluation episodes per target "
        f"and seed. L is the distributional TD loss (cross-entropy, nats; the paper's Table 1 unit). Differences are "
        f"mean ± s.e. of the paired per-episode differences, p from a two-sided paired t-test (criterion p < {analysis['alpha']}).",
        "",
        f"**Observed on every seed: {'yes' if analysis['observed'] else 'no'}** "
        f"(judged on {', '.join(next(iter(analysis['seeds'].values()), {}).get('judged_targets', ['every target']))}).",
        "",
    ]
    for seed, res in analysis["seeds"].items():
        lines += [
            f"## Seed {seed} ({res['env_steps']} env steps, {res['updates']} updates; episodes paired: {res['paired']})",
            "",
            "| target | improvement: agent / random policy / still | agent - random policy | agent - still | "
            "end L: agent / Random baseline / Blind | agent - Random baseline | agent - Blind | observed |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for name, t in res["per_target"].items():
            i, e, tests = t["improvement"], t["end_L"], t["tests"]
            lines.append(
                f"| {name} | {i['agent']:.3f} / {i['random_policy']:.3f} / {i['still_camera']:.3f} "
                f"| {_fmt_test(tests['improvement_vs_random_policy'])} | {_fmt_test(tests['improvement_vs_still_camera'])} "
                f"| {' / '.join(f'{e[r]:.3f}' if r in e else 'not run' for r in ('agent', *BASELINE_ROLES))} "
                f"| {_fmt_test(tests['end_L_vs_random_baseline']) if 'end_L_vs_random_baseline' in tests else 'not run'} "
                f"| {_fmt_test(tests['end_L_vs_blind']) if 'end_L_vs_blind' in tests else 'not run'} "
                f"| {'yes' if t['observed'] else 'no: ' + ', '.join(k for k, v in t['checks'].items() if not v)} |"
            )
        lines.append("")
    for seed, res in analysis["seeds"].items():
        if "behaviours" in res:
            lines += behaviours_markdown(res["behaviours"], f"Seed {seed}: the behaviours of section 4")
        if "tracking" in res:
            from looking.analysis.tracking import tracking_markdown

            lines += tracking_markdown(res["tracking"], f"Seed {seed}: tracking (the paper's open question, section 5)")
    if "time_to_effect" in analysis:
        lines += [
            "## Time to effect",
            "",
            "The earliest milestone whose policy passes the improvement tests on every target (the same episodes per "
            "target, on an evaluation seed of its own: `looking time-to-effect`), and the earliest from which it passes "
            "at every later milestone too (a policy that has not settled can pass once and then fail). A run that "
            "keeps an average of its agent's weights (`--agent.eval-ema-rate`) has a second row, the average tested "
            "in its policy's place.",
            "",
            "| seed | policy | first passing: env steps | training wall s | passing from then on: env steps | training wall s | milestones scanned |",
            "|---|---|---|---|---|---|---|",
        ]
        rows = [(seed, "own", e) for seed, e in analysis["time_to_effect"].items()]
        rows += [(seed, "weight average", e) for seed, e in analysis.get("time_to_effect_ema", {}).items()]
        for seed, policy, e in sorted(rows, key=lambda r: (int(r[0]), r[1] != "own")):
            cells = []
            for steps, wall in ((e["env_steps"], e["wall_s"]), (e.get("stable_env_steps"), e.get("stable_wall_s"))):
                cells += ["not reached" if steps is None else str(steps), "" if wall is None else f"{wall:.0f}"]
            lines.append(f"| {seed} | {policy} | {' | '.join(cells)} | {e['points']} |")
        lines.append("")
    lines += ["## Figures", ""] + [f"![{Path(f).stem}]({Path(f).name})" for f in analysis.get("figures", [])]
    return "\n".join(lines) + "\n"


#: Per-episode fields :func:`demo_episodes` keeps of every role (rounded), and those it keeps of
#: the agent and the random-action policy only (the tracking tests').
EPISODE_FIELDS = ("improvement", "start_L", "end_L", "mean_L")
TRACK_FIELDS = ("uv_track", "own_motion", "visible")


def _rounded(x: Any, digits: int) -> Any:
    if isinstance(x, list):
        return [_rounded(v, digits) for v in x]
    return round(float(x), digits) if isinstance(x, float) else x


def demo_episodes(results: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """A seed's per-episode evidence, compact enough to commit beside its report: for every
    role and target the episode metrics (5 decimals), the hand digests, the end camera
    positions and the camera bot's end poses, and for the agent and the random-action policy the image tracks (3 decimals)."""
    out: dict[str, Any] = {}
    for role, result in results.items():
        per_target = {}
        for name, rec in result["per_target"].items():
            keep = {k: _rounded(rec[k], 5) for k in EPISODE_FIELDS if k in rec}
            keep["hand_digest"] = rec.get("hand_digest")
            keep["end_camera_pos"] = _rounded(rec.get("end_camera_pos", []), 4)
            if rec.get("end_pose"):
                keep["end_pose"] = _rounded(rec["end_pose"], 4)
            if role in ("agent", "random_policy"):
                keep.update({k: _rounded(rec[k], 3) for k in TRACK_FIELDS if k in rec})
            per_target[name] = keep
        out[role] = {k: result.get(k) for k in ("policy", "env_steps", "updates", "seed")} | {"per_target": per_target}
    return out


def make_demo_report(
    out: Path, seeds: list[int], preset: str, episodes_per_target: int, alpha: float = 0.05, targets: tuple[str, ...] | None = None
) -> dict[str, Any]:
    """Analyse every seed (observed when every target in ``targets``, default all, is), draw
    figures 4a (against the random policy's and the still camera's evaluated levels), 6a, 8 and
    the tracking figure per target, and write ``out/report/demo.{json,md}`` and each seed's
    compact per-episode evidence, ``out/report/episodes-sK.json`` (:func:`demo_episodes`)."""
    from looking.analysis import paper_figures as pf
    from looking.analysis.report import curve_groups, figure6a, hand_center

    out = Path(out)
    report = out / "report"
    report.mkdir(parents=True, exist_ok=True)
    loaded = {seed: load_seed(out, seed) for seed in seeds}
    analysis: dict[str, Any] = {
        "preset": preset,
        "episodes_per_target": episodes_per_target,
        "alpha": alpha,
        "seeds": {str(seed): analyse_seed(res, alpha, targets) for seed, res in loaded.items()},
    }
    analysis["observed"] = all(s["observed"] and s["paired"] for s in analysis["seeds"].values())
    effects = {str(seed): _load_effect(out / f"ours-s{seed}") for seed in seeds}
    if any(effects.values()):
        analysis["time_to_effect"] = {seed: e for seed, e in effects.items() if e}
    averaged = {str(seed): _load_effect(out / f"ours-s{seed}", "ema") for seed in seeds}
    if any(averaged.values()):
        analysis["time_to_effect_ema"] = {seed: e for seed, e in averaged.items() if e}
    first = loaded[seeds[0]]["agent"]
    sensors = tuple(first["per_target"])
    figures: list[str] = []
    levels = {
        f"{role.replace('_', ' ')} (eval)": {
            s: float(np.mean([loaded[k][role]["summary"][s]["improvement"] for k in seeds])) for s in sensors
        }
        for role in ("random_policy", "still_camera")
    }
    groups = curve_groups({"Ours, training episodes": [loaded[k]["agent"] for k in seeds]}, "improvement", "episodes")
    figures.append(
        str(
            pf.curves_figure(
                groups,
                sensors,
                report / "fig4a_improvement.png",
                "improvement of L over an episode (nats)",
                "actor episodes",
                f"Figure 4a: training episodes (with exploration noise), mean ± 1.96σ over {len(seeds)} seeds",
                zero_line=True,
                levels=levels,
            )
        )
    )
    figures.append(str(figure6a(first, sensors, report / "fig6a_first_last.png", seed=0)))
    positions = {s: np.array(rec["end_camera_pos"]) for s, rec in first["per_target"].items()}
    figures.append(
        str(
            pf.camera_positions(
                positions, hand_center(first), report / "fig8_camera_positions.png", f"Figure 8: camera end positions (seed {seeds[0]})"
            )
        )
    )
    from looking.analysis.tracking import tracking_figure

    random_first = loaded[seeds[0]]["random_policy"]["per_target"]
    for s, rec in first["per_target"].items():
        if "uv_track" in rec and "uv_track" in random_first[s]:
            path = report / f"tracking_{s.replace(':', '_')}.png"
            figures.append(str(tracking_figure(rec, random_first[s], path, f"{s}: the target's image track over one episode (seed {seeds[0]})")))
    analysis["figures"] = figures
    for seed, res in loaded.items():
        write_atomic_text(report / f"episodes-s{seed}.json", json.dumps(demo_episodes(res), separators=(",", ":")))
    write_atomic_text(report / "demo.json", json.dumps(analysis, indent=2))
    write_atomic_text(report / "demo.md", demo_markdown(analysis))
    return analysis
