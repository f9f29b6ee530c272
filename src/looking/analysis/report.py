"""``looking report``: Table 1 and figures 1, 4 to 9 and an episode video from result files.

Given run, baseline or experiment directories, it finds every ``eval/agent.json``, writes
``table1.md`` / ``table1.csv`` (with the paired steps between neighbouring rows, also in
``table1_steps.json``) and, as far as the runs allow, the figures; ``report.md``
links them and says which figure needs which runs when one cannot be drawn.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from looking.analysis import paper_figures as pf
from looking.analysis.episodes import record_run_episodes
from looking.analysis.table import (
    agent_view_markdown,
    agent_view_steps,
    build_table,
    camera_label,
    find_results,
    neighbour_steps,
    paper_markdown,
    steps_markdown,
    to_csv,
    to_markdown,
)
from looking.config import run_config_from_dict
from looking.errors import InputError, MissingInput
from looking.training.checkpoint import write_atomic_text
from looking.training.logger import read_metrics

log = logging.getLogger(__name__)


def _write(path: Path, text: str) -> Path:
    write_atomic_text(path, text)
    return path


def _ours(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Results of the method's own trained runs (with a run directory to read)."""
    return [r for r in results if r["method"] == "ours" and r.get("run_dir")]


def _env(r: dict[str, Any]) -> dict[str, Any]:
    return r["config"]["env"]


def _is_plain(r: dict[str, Any]) -> bool:
    """Whether a result was made under Table 1's conditions."""
    env = _env(r)
    return env["sensor_noise_alpha"] == 0 and env["camera"]["fovea_offset"] == 0 and not env["occluder"]


def _series(run_dir: str, metric: str, x_key: str, steps_per_episode: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per target: (x, metric) of a run's episode records; x is wall seconds or episodes."""
    out: dict[str, tuple[list, list]] = {}
    for rec in read_metrics(Path(run_dir)):
        if rec.get("kind") != "episode" or rec.get(f"{metric}/{rec['target']}") is None:
            continue
        x = rec["wall_s"] if x_key == "wall_s" else rec["env_steps"] / steps_per_episode
        xs, ys = out.setdefault(rec["target"], ([], []))
        xs.append(x)
        ys.append(rec[f"{metric}/{rec['target']}"])
    return {k: (np.array(x, float), np.array(y, float)) for k, (x, y) in out.items()}


def curve_groups(runs: dict[str, list[dict[str, Any]]], metric: str, x_key: str) -> dict[str, dict[str, list]]:
    """``{label: {sensor: [(x, y) per run]}}`` of an episode metric for :func:`~looking.analysis.paper_figures.curves_figure`;
    ``x_key`` ``wall_s`` (seconds) or ``episodes``."""
    groups: dict[str, dict[str, list]] = {}
    for label, rs in runs.items():
        per_sensor: dict[str, list] = {}
        for r in rs:
            spe = int(round(_env(r)["episode_seconds"] / _env(r)["control_dt"]))
            for sensor, xy in _series(r["run_dir"], metric, x_key, spe).items():
                per_sensor.setdefault(sensor, []).append(xy)
        groups[label] = per_sensor
    return groups


def _end_uv(rs: list[dict[str, Any]], scale: int = 0) -> dict[str, np.ndarray]:
    """Per target: the (u, v) of the target at episode end in scale ``scale``, all episodes."""
    out: dict[str, list] = {}
    for r in rs:
        for sensor, rec in r["per_target"].items():
            out.setdefault(sensor, []).extend(np.asarray(uv)[scale] for uv in rec["end_uv"])
    return {k: np.array(v) for k, v in out.items()}


def make_report(paths: list[Path], out: Path, video: bool = True, seed: int = 0) -> dict[str, Any]:
    """Write the report into ``out``; returns {"files": [...], "skipped": {figure: why}, "rows": ...,
    "policies": {result file: the policy it evaluated}}. Episodes rendered for the figures use each
    run's evaluation policy (its weight average where it keeps one)."""
    out = Path(out)
    missing = [str(p) for p in paths if not Path(p).exists()]
    if missing:
        raise MissingInput(f"{', '.join(missing)} does not exist; give run, baseline or experiment directories (or result JSON files)")
    results = find_results(paths)
    if not results:
        raise MissingInput(f"no eval/agent.json under {', '.join(map(str, paths))}: run looking evaluate or looking baseline first")
    out.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    skipped: dict[str, str] = {}
    # Table 1 compares methods under the paper's main conditions only: runs with sensor
    # noise, an off-centre fovea or the occluder belong to figures 5, 7 and 9, so a sweep of
    # those alone (looking experiment fovea) gets its figures without a table.
    in_table = [r for r in results if _is_plain(r)]
    if in_table:
        table_md, sensors, rows = _write_table1(in_table, results, out, files)
    else:
        sensors = tuple(results[0]["per_target"])
        if any(tuple(r["per_target"]) != sensors for r in results):
            raise InputError("results disagree on target sensors: report them separately")
        why = "no result under Table 1's conditions (no sensor noise, centred fovea, no occluder)"
        skipped["table1"] = why
        table_md, rows = f"({why})\n", []
    tests: list[str] = []  # markdown lines of the behaviours' tests
    ours = _ours(results)
    plain = [r for r in ours if _is_plain(r)]

    # Figure 1: the foveal view for a sample frame.
    try:
        files.append(_figure1(results, out / "fig1_view.png", seed))
    except Exception as error:  # a figure must not sink the table
        skipped["fig1"] = f"{type(error).__name__}: {error}"

    # Figure 4: improvement and mean L against wall time, per camera.
    by_camera: dict[str, list] = {}
    for r in plain:
        by_camera.setdefault(camera_label(r), []).append(r)
    if by_camera:
        for metric, name, ylabel in (
            ("improvement", "fig4a_improvement.png", "improvement of L over an episode"),
            ("mean_L", "fig4b_mean_L.png", "L, episode mean"),
        ):
            groups = curve_groups(by_camera, metric, "wall_s")
            files.append(
                pf.curves_figure(
                    groups,
                    sensors,
                    out / name,
                    ylabel,
                    "wall time (s)",
                    f"Figure 4: {metric}, mean ± 1.96σ over seeds",
                    zero_line=metric == "improvement",
                )
            )
    else:
        skipped["fig4"] = "needs Ours runs (looking train + looking evaluate, or looking experiment table1)"

    # Figure 5: the sensor-noise sweep.
    by_alpha: dict[str, list] = {}
    for r in ours:
        if _env(r)["camera"]["fovea_offset"] == 0 and not _env(r)["occluder"]:
            by_alpha.setdefault(f"α = {_env(r)['sensor_noise_alpha']:g} ({r['camera']})", []).append(r)
    if len({_env(r)["sensor_noise_alpha"] for rs in by_alpha.values() for r in rs}) >= 2:
        groups = curve_groups(dict(sorted(by_alpha.items())), "improvement", "episodes")
        files.append(
            pf.curves_figure(
                groups, sensors, out / "fig5_noise.png", "improvement of L", "actor episodes", "Figure 5: sensor noise", zero_line=True
            )
        )
    else:
        skipped["fig5"] = "needs Ours runs at two or more sensor_noise_alpha values (looking experiment noise)"

    # Figure 6: first and last frames; behavioural-fovea histograms, conventional and foveal.
    if plain:
        groups = {
            f"Ours ({cam})": _end_uv([r for r in plain if r["camera"] == cam])
            for cam in ("conventional", "foveal")
            if any(r["camera"] == cam for r in plain)
        }
        files.append(
            pf.uv_histograms(
                groups, sensors, out / "fig6bc_behavioral_fovea.png", "Figure 6b/c: target location at episode end (widest scale)"
            )
        )
        try:
            files.append(figure6a(plain[-1], sensors, out / "fig6a_first_last.png", seed))
        except Exception as error:
            skipped["fig6a"] = f"{type(error).__name__}: {error}"
    else:
        skipped["fig6"] = "needs Ours runs without noise, offset fovea or occluder"

    # Figure 7: off-centre fovea.
    by_offset: dict[float, list] = {}
    for r in ours:
        if r["camera"] == "foveal" and not _env(r)["occluder"] and _env(r)["sensor_noise_alpha"] == 0:
            by_offset.setdefault(float(_env(r)["camera"]["fovea_offset"]), []).append(r)
    if len(by_offset) >= 2:
        groups = {f"offset {k:+g}": _end_uv(v) for k, v in sorted(by_offset.items())}
        files.append(
            pf.uv_histograms(groups, sensors, out / "fig7_fovea_offset.png", "Figure 7: target location at episode end, off-centre fovea")
        )
        tests += fovea_pull_lines(by_offset, sensors)
    else:
        skipped["fig7"] = "needs foveal Ours runs at two or more fovea_offset values (looking experiment fovea)"

    # Figure 8: camera end positions of one agent.
    if plain:
        r = next((x for x in plain if x["camera"] == "foveal"), plain[0])
        positions = {s: np.array(rec["end_camera_pos"]) for s, rec in r["per_target"].items()}
        files.append(
            pf.camera_positions(
                positions,
                hand_center(r),
                out / "fig8_camera_positions.png",
                f"Figure 8: camera end positions ({r['camera']}, seed {r['seed']})",
            )
        )
    else:
        skipped["fig8"] = "needs an Ours run"

    # Figure 9: occluder trajectories.
    occluded = [r for r in ours if _env(r)["occluder"]]
    if occluded:
        try:
            files.append(_figure9(occluded[0], out / "fig9_occluder.png", seed))
        except Exception as error:
            skipped["fig9"] = f"{type(error).__name__}: {error}"
    else:
        skipped["fig9"] = "needs an Ours run trained with --env.occluder (looking experiment occluder)"

    # An episode video.
    if video and plain:
        from looking.analysis.episodes import write_video

        r = next((x for x in plain if x["camera"] == "foveal"), plain[0])
        (rec,) = record_run_episodes(r["run_dir"], [{"seed": seed, "target": 0}], overview=True)
        files.append(write_video(rec, out / f"episode_{sensors[0]}.mp4"))

    lines = [
        "# Report",
        "",
        f"From {len(results)} result files.",
        "",
        "## Table 1",
        "",
        table_md,
        "",
        "## Figures",
        "",
    ]
    lines += [f"![{f.stem}]({f.name})" if f.suffix == ".png" else f"- [{f.name}]({f.name})" for f in files if f.suffix in (".png", ".mp4")]
    if tests:
        lines += ["", "## Tests of the figures' claims", ""] + tests
    if skipped:
        lines += ["", "## Not drawn", ""] + [f"- {k}: {v}" for k, v in skipped.items()]
    files.append(_write(out / "report.md", "\n".join(lines) + "\n"))
    # the policy each result was evaluated with (a run keeping a weight average is judged by it)
    policies = {r.get("path", "?"): r.get("policy", "agent") for r in results}
    return {"files": [str(f) for f in files], "skipped": skipped, "rows": rows, "policies": policies}


def _write_table1(in_table: list[dict[str, Any]], results: list[dict[str, Any]], out: Path, files: list[Path]) -> tuple[str, tuple[str, ...], list[str]]:
    """Write ``table1.md`` (Table 1, its paired steps, the paper's rows), ``table1.csv`` and
    ``table1_steps.json`` into ``out``, appending them to ``files``; returns the Markdown,
    the target sensors and the table's row names."""
    table = build_table(in_table)
    scale_lines = sorted(
        {
            f"- {r['method']} ({r['camera']}), seed {r.get('seed')}: {r.get('env_steps', '?')} env steps, {r.get('updates', '?')} updates, preset {r.get('preset', '?')}"
            for r in results
        }
    )
    note = "Scale of each result:\n" + "\n".join(scale_lines)
    try:
        steps = neighbour_steps(in_table)
        steps_md = steps_markdown(steps)
        files.append(
            _write(out / "table1_steps.json", json.dumps([dataclasses.asdict(st) | {"holds": st.holds} for st in steps], indent=2))
        )
    except ValueError as error:  # results of one seed on different episodes: no paired steps
        steps_md = f"(no paired steps: {error})\n"
    try:
        views = agent_view_steps(in_table)
        if views:
            steps_md += "\nThe Oracle's agent views (Ours' typical end view of each target as a still pose):\n\n" + agent_view_markdown(views)
            files.append(_write(out / "table1_agent_views.json", json.dumps([dataclasses.asdict(st) for st in views], indent=2)))
    except ValueError as error:
        steps_md += f"\n(no agent-view steps: {error})\n"
    table_md = (
        to_markdown(table, note)
        + "\nPaired steps between neighbouring rows:\n\n"
        + steps_md
        + "\nThe paper's Table 1 (10 seeds, ~72 h on 512 actors and a TPU):\n\n"
        + paper_markdown(table.sensors)
    )
    files.append(_write(out / "table1.md", table_md))
    files.append(_write(out / "table1.csv", to_csv(table)))
    return table_md, table.sensors, [table.row_name(k) for k in table.rows()]


def fovea_pull_lines(by_offset: dict[float, list[dict[str, Any]]], sensors: tuple[str, ...]) -> list[str]:
    """Figure 7's claim tested per target between the leftmost and rightmost fovea offsets
    (:func:`looking.analysis.behaviours.fovea_pull`, every run at an offset pooled)."""
    from looking.analysis.behaviours import fovea_pull

    lo, hi = min(by_offset), max(by_offset)

    def pooled(rs: list[dict[str, Any]], sensor: str) -> dict[str, list]:
        recs = [r["per_target"][sensor] for r in rs]
        return {k: [x for rec in recs for x in rec[k]] for k in ("end_uv", "end_visible")}

    lines = [
        f"Figure 7, the fovea pulls the framing: mean end u (widest scale, episodes ending in view) with the fovea at "
        f"{lo:+g} and at {hi:+g}; the claim holds when the second is larger (Welch's t-test, p < 0.05).",
        "",
        "| target | mean end u at " + f"{lo:+g} | at {hi:+g} | difference | p | holds | distance from the fovea at {lo:+g} / {hi:+g} |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in sensors:
        t = fovea_pull(pooled(by_offset[lo], s), pooled(by_offset[hi], s), lo, hi)
        if "mean_u" in t:
            held = "yes" if t["holds"] else "no"
            lines.append(
                f"| {s} | {t['mean_u'][0]:+.3f} | {t['mean_u'][1]:+.3f} | {t['diff']:+.3f} | {t['p']:.2g} | {held} "
                f"| {t['from_fovea'][0]:.3f} / {t['from_fovea'][1]:.3f} |"
            )
        else:
            lines.append(f"| {s} | - | - | - | - | no: {t['reason']} | - |")
    return lines + [""]


# -- figures that render episodes ---------------------------------------------------------


def hand_center(r: dict[str, Any]) -> np.ndarray:
    """World position of the hand's centre in a result's scene."""
    from looking.env.scene import build_scene

    cfg = run_config_from_dict(r["config"])
    return build_scene(cfg.env)[1].center


def _figure1(results: list[dict[str, Any]], path: Path, seed: int) -> Path:
    from looking.analysis.figures import render_figure1

    r = next((x for x in results if x["camera"] == "foveal"), results[0])
    cfg = run_config_from_dict(r["config"])
    return render_figure1(cfg.env.replace(camera_pose=None), path, seed=seed)


def figure6a(r: dict[str, Any], sensors: tuple[str, ...], path: Path, seed: int) -> Path:
    """Figure 6a of a result's run: one episode per target (reset seed ``seed + k``), first and last frame."""
    recs = record_run_episodes(r["run_dir"], [{"seed": seed + k, "target": k} for k in range(len(sensors))])
    panels = {name: (rec.frames[0][0], rec.frames[-1][0], rec.uv[0][0], rec.uv[-1][0]) for name, rec in zip(sensors, recs)}
    return pf.first_last_frames(panels, path, f"Figure 6a: first and last frames (widest scale, {r['camera']}), target circled")


def _figure9(r: dict[str, Any], path: Path, seed: int) -> Path:
    """Figure 9 of a result's run for its last target (the paper's set ends with the wrists,
    which the agent learns to serve): see :func:`figure9`."""
    return figure9(r["run_dir"], path, len(r["config"]["env"]["target_sensors"]) - 1, seed)


def figure9(run_dir: str | Path, path: Path, target: int, seed: int, search: int = 500) -> Path:
    """Figure 9 of a run trained with the occluding board: the camera's path from the same
    initial conditions with the board and with it hidden, for target index ``target``, on the
    first reset seed from ``seed`` on (within ``search``) whose episode starts with the
    target behind the board, so the figure shows the case the paper's does."""
    from looking.env.gym import LookAtEnv

    raw = json.loads((Path(run_dir) / "config.json").read_text())
    cfg = run_config_from_dict(raw)
    env = LookAtEnv(cfg.env)
    try:
        start = next((s for s in range(seed, seed + search) if env.reset(seed=s, options={"target_index": target})[1]["target_occluded"]), None)
    finally:
        env.close()
    if start is None:
        raise InputError(f"no reset seed in [{seed}, {seed + search}) starts with the target behind the board")
    recs = record_run_episodes(run_dir, [{"seed": start, "target": target, "hide_occluder": hide} for hide in (False, True)])
    runs = [
        {"label": label, "trajectory": np.array(rec.camera_pos), "occluder": rec.occluder}
        for label, rec in zip(("with the occluder", "occluder removed"), recs)
    ]
    name = cfg.env.target_sensors[target]
    return pf.occluder_trajectories(
        runs, hand_center({"config": raw}), path, f"Figure 9: camera paths from the same start, target {name} behind the board (reset seed {start})"
    )
