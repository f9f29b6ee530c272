"""Table 1: the target sensor's prediction error at episode end, per method and camera,
aggregated over seeds as mean +- 1.96 sigma, with significance against "Ours".

Input: the JSON files ``looking evaluate`` and ``looking baseline`` write (one per run and
seed). A seed's value in a cell is its mean ``end_L`` over evaluation episodes; sigma is the
standard deviation over seeds (ddof = 1), as in the paper. With a single seed, sigma is taken
over that seed's episodes instead, and the cell says so. Significance: Welch's t-test of
each baseline against Ours with the same camera, over seeds (over episodes with one seed),
two-sided, at ``alpha``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from looking.analysis.stats import paired_t, same_episodes
from looking.config import PAPER_TARGETS
from looking.errors import InputError, MissingInput

#: Row order of the paper's Table 1.
ROW_ORDER = ("blind", "random", "geometric", "ours", "oracle")
ROW_NAMES = {"blind": "Blind", "random": "Random", "geometric": "Geometric", "ours": "Ours", "oracle": "Oracle"}
CAMERA_TAG = {"conventional": "c", "foveal": "f"}
#: The paper's Table 1 (columns in the default target order), for side-by-side reports.
PAPER_TABLE1: dict[str, tuple[tuple[float, float], ...]] = {
    "Blind (c)": ((0.680, 0.020), (4.12, 0.065), (4.11, 0.073), (3.84, 0.059), (4.08, 0.051)),
    "Random (c)": ((0.667, 0.067), (4.16, 0.034), (4.16, 0.056), (3.51, 0.069), (3.61, 0.050)),
    "Random (f)": ((0.648, 0.048), (4.07, 0.033), (4.09, 0.068), (3.41, 0.054), (3.58, 0.077)),
    "Geometric (c)": ((0.620, 0.001), (4.12, 0.033), (4.10, 0.026), (3.57, 0.038), (3.79, 0.027)),
    "Geometric (f)": ((0.566, 0.046), (3.75, 0.037), (3.61, 0.044), (2.55, 0.043), (2.84, 0.057)),
    "Ours (c)": ((0.582, 0.062), (3.24, 0.070), (2.98, 0.061), (1.73, 0.054), (2.17, 0.048)),
    "Ours (f)": ((0.606, 0.046), (3.11, 0.050), (2.75, 0.071), (1.65, 0.047), (1.93, 0.051)),
    "Oracle (c)": ((0.480, 0.020), (2.80, 0.096), (2.53, 0.025), (1.45, 0.017), (1.62, 0.026)),
    "Oracle (f)": ((0.587, 0.022), (2.80, 0.030), (2.53, 0.032), (1.45, 0.009), (1.66, 0.010)),
}


#: The paper's camera resolution; rows at another one are labelled with theirs.
PAPER_RESOLUTION = 21


def camera_label(r: dict[str, Any]) -> str:
    """A result's camera for grouping: its kind, with the resolution when not the paper's."""
    res = r.get("config", {}).get("env", {}).get("camera", {}).get("resolution", PAPER_RESOLUTION)
    return r["camera"] if res == PAPER_RESOLUTION else f"{r['camera']} {res} px"


def mean_ci(values: list[float] | np.ndarray, z: float = 1.96) -> tuple[float, float]:
    """Mean and ``z`` standard deviations (ddof = 1; NaN for fewer than two values)."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        raise ValueError("mean_ci of no values")
    half = z * float(x.std(ddof=1)) if x.size >= 2 else math.nan
    return float(x.mean()), half


def welch_p(a: list[float] | np.ndarray, b: list[float] | np.ndarray) -> float:
    """Two-sided p-value of Welch's t-test (NaN when either side has < 2 values or no spread)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.size < 2 or b.size < 2 or (a.std() == 0 and b.std() == 0):
        return math.nan
    return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


@dataclass
class Cell:
    """One method x camera x sensor entry."""

    per_seed: list[float]
    episodes: list[float]
    mean: float = math.nan
    ci: float = math.nan
    p_vs_ours: float = math.nan
    significant: bool = False

    @property
    def over(self) -> str:
        """What sigma and the test are taken over: ``seeds``, or ``episodes`` with one seed."""
        return "seeds" if len(self.per_seed) >= 2 else "episodes"

    def samples(self) -> list[float]:
        """What the spread and the test are computed over."""
        return self.per_seed if len(self.per_seed) >= 2 else self.episodes


@dataclass
class Table:
    """Table 1 as numbers: ``cells[(method, camera)][sensor]``."""

    sensors: tuple[str, ...]
    cells: dict[tuple[str, str], dict[str, Cell]] = field(default_factory=dict)
    alpha: float = 0.05

    def rows(self) -> list[tuple[str, str]]:
        """(method, camera) keys in the paper's order, conventional before foveal."""
        order = {m: i for i, m in enumerate(ROW_ORDER)}
        return sorted(self.cells, key=lambda k: (order.get(k[0], 99), not k[1].startswith("conventional"), k))

    @staticmethod
    def row_name(key: tuple[str, str]) -> str:
        """The paper's row label, e.g. ``Ours (f)``."""
        return f"{ROW_NAMES.get(key[0], key[0])} ({CAMERA_TAG.get(key[1], key[1])})"


def build_table(results: list[dict[str, Any]], alpha: float = 0.05) -> Table:
    """Aggregate evaluation results (each with method, camera, seed, per_target)."""
    if not results:
        raise InputError("no evaluation results to tabulate")
    sensors = tuple(results[0]["per_target"])
    table = Table(sensors, alpha=alpha)
    grouped: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in results:
        for key in ("method", "camera", "per_target"):
            if key not in r:
                raise InputError(f"evaluation result {r.get('path', '?')} has no {key!r}; was it written by looking evaluate/baseline?")
        if tuple(r["per_target"]) != sensors:
            raise InputError(f"results disagree on target sensors: {tuple(r['per_target'])} vs {sensors}")
        grouped.setdefault((r["method"], camera_label(r)), []).append(r)
    for key, runs in grouped.items():
        row = {}
        for s in sensors:
            per_seed = [float(np.mean(r["per_target"][s]["end_L"])) for r in runs]
            episodes = [float(v) for r in runs for v in r["per_target"][s]["end_L"]]
            cell = Cell(per_seed, episodes)
            cell.mean = float(np.mean(per_seed))
            cell.ci = mean_ci(cell.samples())[1]
            row[s] = cell
        table.cells[key] = row
    for (method, camera), row in table.cells.items():
        ours = table.cells.get(("ours", camera))
        if method == "ours" or ours is None:
            continue
        for s, cell in row.items():
            cell.p_vs_ours = welch_p(cell.samples(), ours[s].samples())
            cell.significant = bool(cell.p_vs_ours < alpha)
    return table


@dataclass
class Step:
    """The paired difference between two neighbouring rows of Table 1 for one camera and
    sensor: ``upper``'s end L minus ``lower``'s on the same evaluation episodes, pooled
    over the seeds both rows have (positive: the lower row, nearer Ours, is better)."""

    upper: str
    lower: str
    camera: str
    sensor: str
    seeds: list[int]
    test: dict[str, float]
    alpha: float = 0.05

    @property
    def holds(self) -> bool:
        """Whether the step goes the paper's way: positive, by a two-sided paired t at alpha."""
        return bool(self.test["mean_diff"] > 0 and self.test["p"] < self.alpha)


#: The order of Table 1's claim, worst first (Ours < Geometric < Random < Blind), then Oracle.
STEP_ORDER = ("blind", "random", "geometric", "ours", "oracle")


def _episodes(r: dict[str, Any], sensor: str) -> tuple[np.ndarray, np.ndarray | None]:
    return _record_episodes(r["per_target"][sensor])


def _record_episodes(rec: dict[str, Any]) -> tuple[np.ndarray, np.ndarray | None]:
    """One evaluation record's per-episode end L and hand digests (None where it has none)."""
    digest = np.asarray(rec["hand_digest"], dtype=float) if rec.get("hand_digest") is not None else None
    return np.asarray(rec["end_L"], dtype=float), digest


def _check_paired(a: np.ndarray, b: np.ndarray, da: np.ndarray | None, db: np.ndarray | None, what: str, advice: str = "") -> None:
    """Refuse two rows' episodes unless they are the same ones: as many, each with an equal digest."""
    if a.shape != b.shape or da is None or db is None or not same_episodes(da, db):
        raise InputError(f"{what}: not the same evaluation episodes ({_differing(a, b, da, db)}){advice}")


def _differing(a: np.ndarray, b: np.ndarray, da: np.ndarray | None, db: np.ndarray | None) -> str:
    """Why two rows' episodes are not the same ones, in a few words."""
    if a.shape != b.shape:
        return f"{len(a)} against {len(b)} episodes"
    if da is None or db is None:
        return "a file without hand digests"
    return f"the hand digests differ in {int(np.sum(np.asarray(da) != np.asarray(db)))} of {len(a)} episodes"


def neighbour_steps(results: list[dict[str, Any]], alpha: float = 0.05) -> list[Step]:
    """Paired tests between neighbouring rows (in :data:`STEP_ORDER`, skipping absent ones)
    of each camera and sensor.

    Every method of a training seed is evaluated on the same episodes (environment seed
    ``seed + EVAL_SEED_OFFSET``: the same hand motion; the camera's start differs by
    method), so row against row is paired episode by episode. Episodes are pooled over the
    seeds that both rows have. Raises ``ValueError`` when two results of one seed did not
    play the same hand motion (different episode counts or hand digests)."""
    by_key: dict[tuple[str, str, int], dict[str, Any]] = {}
    for r in results:
        key = (r["method"], camera_label(r), int(r.get("seed", 0)))
        if key in by_key:
            raise InputError(f"two results for {key[0]} ({key[1]}), seed {key[2]}: {by_key[key].get('path', '?')} and {r.get('path', '?')}")
        by_key[key] = r
    cameras = sorted({k[1] for k in by_key})
    sensors = tuple(results[0]["per_target"]) if results else ()
    steps = []
    for camera in cameras:
        present = [m for m in STEP_ORDER if any(k[0] == m and k[1] == camera for k in by_key)]
        for upper, lower in zip(present, present[1:]):
            seeds = sorted(k[2] for k in by_key if k[0] == upper and k[1] == camera and (lower, camera, k[2]) in by_key)
            if not seeds:
                continue
            for sensor in sensors:
                a_all, b_all = [], []
                for seed in seeds:
                    (a, da), (b, db) = _episodes(by_key[(upper, camera, seed)], sensor), _episodes(by_key[(lower, camera, seed)], sensor)
                    _check_paired(
                        a, b, da, db, f"{upper} and {lower} ({camera}), seed {seed}, {sensor}",
                        "; evaluate every method of a seed with the same --seed and --episodes-per-target, with this version "
                        "(see analysis.table.same_episodes)",
                    )
                    a_all.append(a)
                    b_all.append(b)
                if sum(len(a) for a in a_all) < 2:
                    continue
                test = paired_t(np.concatenate(a_all), np.concatenate(b_all))
                steps.append(Step(upper, lower, camera, sensor, seeds, test, alpha))
    return steps


#: Row names of the steps about the Oracle's agent views (:func:`agent_view_steps`).
AGENT_VIEW_ROWS = {"agent_view": "Still at Ours' end view", "sweep": "The sweep's best still pose"}


def agent_view_steps(results: list[dict[str, Any]], alpha: float = 0.05) -> list[Step]:
    """Where an Oracle result has agent views (``looking experiment table1``: Ours' typical end
    view of each target as a still pose), two paired tests per camera and target, on that
    target's evaluation episodes pooled over seeds: Ours − the still camera at Ours' end view
    (positive: at its own view the moving camera predicts worse than a still one; the paper's
    second possibility for the gap to the Oracle) and the sweep's best pose − that view
    (positive: the agent's view is the better still view; negative: it picks a worse one).
    Refuses episodes whose hand digests differ, as :func:`neighbour_steps` does."""
    ours = {(camera_label(r), int(r.get("seed", 0))): r for r in results if r["method"] == "ours"}
    pooled: dict[tuple[str, str, str], tuple[list[int], list[np.ndarray], list[np.ndarray]]] = {}
    for r in results:
        if r["method"] != "oracle" or not r.get("agent_views"):
            continue
        camera, seed = camera_label(r), int(r.get("seed", 0))
        for target, view in r["agent_views"].items():
            view_L, view_d = _record_episodes(view)
            pairs = [("sweep", view["sweep_best"])]
            if (camera, seed) in ours and target in ours[(camera, seed)]["per_target"]:
                pairs.insert(0, ("ours", ours[(camera, seed)]["per_target"][target]))
            for upper, rec in pairs:
                a, da = _record_episodes(rec)
                _check_paired(a, view_L, da, view_d, f"{upper} and the agent view of {target} ({camera}), seed {seed}")
                seeds, uppers, lowers = pooled.setdefault((camera, upper, target), ([], [], []))
                seeds.append(seed)
                uppers.append(a)
                lowers.append(view_L)
    steps = []
    for (camera, upper, target), (seeds, uppers, lowers) in pooled.items():
        if sum(len(a) for a in uppers) >= 2:
            steps.append(Step(upper, "agent_view", camera, target, sorted(seeds), paired_t(np.concatenate(uppers), np.concatenate(lowers)), alpha))
    return steps


def agent_view_markdown(steps: list[Step]) -> str:
    """:func:`agent_view_steps` as a Markdown table (the differences in nats, upper minus the agent view)."""
    if not steps:
        return ""
    sensors = list(dict.fromkeys(s.sensor for s in steps))
    rows: dict[tuple[str, str], dict[str, Step]] = {}
    for s in steps:
        rows.setdefault((s.camera, s.upper), {})[s.sensor] = s
    lines = ["| step | " + " | ".join(sensors) + " |", "|---|" + "---|" * len(sensors)]
    for (camera, upper), cells in rows.items():
        name = ROW_NAMES.get(upper, AGENT_VIEW_ROWS.get(upper, upper))
        label = f"{name} − still at Ours' end view ({CAMERA_TAG.get(camera, camera)})"
        lines.append(f"| {label} | " + " | ".join(_agent_cell(cells.get(s)) for s in sensors) + " |")
    return (
        "\n".join(lines)
        + "\n\nEach target's episodes only, paired, pooled over seeds (two-sided paired t). Ours − the still camera at "
        "Ours' end view > 0: at its own view the moving camera predicts worse than a still one there. The sweep's best − "
        "that view > 0: the agent's view is the better still view (the sweep misses it); < 0: the agent picks a worse one.\n"
    )


def _agent_cell(step: Step | None) -> str:
    if step is None:
        return "n/a"
    t = step.test
    text = f"{t['mean_diff']:+.3f} (p = {t['p']:.2g}, n = {t['n']})"
    return f"**{text}**" if t["p"] < step.alpha else text


def _step_cell(step: Step | None) -> str:
    if step is None:
        return "n/a"
    t = step.test
    text = f"{t['mean_diff']:+.3f} (p = {t['p']:.2g}, n = {t['n']})"
    return f"**{text}**" if step.holds else text


def steps_markdown(steps: list[Step]) -> str:
    """The neighbouring-row steps as a Markdown table: mean paired difference (upper minus
    lower, nats), its p-value and whether the step goes the paper's way."""
    if not steps:
        return "(none: no two neighbouring rows share a seed, a camera and at least two evaluation episodes)\n"
    sensors = list(dict.fromkeys(s.sensor for s in steps))
    head = "| step | " + " | ".join(sensors) + " |\n|---|" + "---|" * len(sensors) + "\n"
    rows: dict[tuple[str, str, str], dict[str, Step]] = {}
    for s in steps:
        rows.setdefault((s.camera, s.upper, s.lower), {})[s.sensor] = s
    lines = []
    for (camera, upper, lower), cells in rows.items():
        tag = CAMERA_TAG.get(camera, camera)
        n_seeds = len(next(iter(cells.values())).seeds)
        label = f"{ROW_NAMES.get(upper, upper)} − {ROW_NAMES.get(lower, lower)} ({tag}) [{n_seeds} seed{'s' if n_seeds != 1 else ''}]"
        lines.append(f"| {label} | " + " | ".join(_step_cell(cells.get(s)) for s in sensors) + " |")
    alpha = steps[0].alpha
    legend = (
        "\nPaired differences between neighbouring rows: the upper row's end L minus the lower row's on the same "
        "evaluation episodes (same hand motion), pooled over the seeds both rows have; two-sided paired t-test. "
        f"Bold: positive at p < {alpha}, the step goes the paper's way (Ours < Geometric < Random < Blind).\n"
    )
    return head + "\n".join(lines) + "\n" + legend


def _fmt(cell: Cell) -> str:
    ci = "n/a" if math.isnan(cell.ci) else f"{cell.ci:.3f}"
    text = f"{cell.mean:.3f} ± {ci}"
    if cell.significant:
        text += " *"
    return text


def to_markdown(table: Table, note: str = "") -> str:
    """The table in the paper's layout, with a legend and, where columns match, the paper's."""
    head = "| | " + " | ".join(table.sensors) + " |\n|---|" + "---|" * len(table.sensors) + "\n"
    lines = []
    for key in table.rows():
        row = table.cells[key]
        n = len(next(iter(row.values())).per_seed)
        lines.append(
            f"| {table.row_name(key)} [{n} seed{'s' if n != 1 else ''}] | " + " | ".join(_fmt(row[s]) for s in table.sensors) + " |"
        )
    legend = (
        f"\nMean over seeds of the target's prediction error L at episode end (lower is better) ± 1.96 σ. "
        f"L is the distributional TD loss (cross-entropy against the projected target, nats), the paper's unit. "
        f"σ over seeds (ddof 1); rows with one seed take σ over its evaluation episodes. "
        f"`*`: differs from Ours with the same camera by Welch's t-test, p < {table.alpha}.\n"
    )
    return head + "\n".join(lines) + "\n" + legend + (f"\n{note}\n" if note else "")


def paper_markdown(sensors: tuple[str, ...]) -> str:
    """The paper's Table 1 as Markdown, for those of ``sensors`` that are its five targets."""
    shown = [s for s in sensors if s in PAPER_TARGETS]
    if not shown:
        return "(none of these targets is in the paper's Table 1)\n"
    cols = [PAPER_TARGETS.index(s) for s in shown]
    head = "| paper | " + " | ".join(shown) + " |\n|---|" + "---|" * len(shown) + "\n"
    rows = [f"| {name} | " + " | ".join(f"{vals[i][0]:.3g} ± {vals[i][1]:.3g}" for i in cols) + " |" for name, vals in PAPER_TABLE1.items()]
    return head + "\n".join(rows) + "\n"


def to_csv(table: Table) -> str:
    """One line per row and sensor: mean, 1.96 sigma, what sigma is over, seeds, p vs Ours."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["row", "method", "camera", "sensor", "mean", "ci_1.96sigma", "sigma_over", "seeds", "p_vs_ours", "significant"])
    for key in table.rows():
        for s, c in table.cells[key].items():
            w.writerow(
                [
                    table.row_name(key),
                    key[0],
                    key[1],
                    s,
                    f"{c.mean:.6g}",
                    f"{c.ci:.6g}",
                    c.over,
                    len(c.per_seed),
                    f"{c.p_vs_ours:.4g}",
                    int(c.significant),
                ]
            )
    return buf.getvalue()


def _method_result(eval_dir: Path) -> Path | None:
    """A run's row in the table: ``eval/agent.json`` (what ``looking baseline`` and ``looking
    evaluate`` write), or ``eval/ema.json`` where the run keeps a weight average and was
    evaluated with it (``looking evaluate``'s default for such a run)."""
    agent, ema = eval_dir / "agent.json", eval_dir / "ema.json"
    config = eval_dir.parent / "config.json"
    if ema.exists() and (not agent.exists() or (config.exists() and (json.loads(config.read_text()).get("agent") or {}).get("eval_ema_rate"))):
        return ema
    return agent if agent.exists() else None


def find_results(paths: list[Path]) -> list[dict[str, Any]]:
    """Every run's result (``eval/agent.json``, or ``eval/ema.json`` for a run judged by its
    weight average) under ``paths`` (run, baseline or experiment directories, or the JSON files
    themselves), each with its ``path`` added."""
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_file():
            files.append(p)
        elif p.is_dir():
            dirs = sorted({f.parent for f in (*p.rglob("eval/agent.json"), *p.rglob("eval/ema.json"))})
            files.extend(f for f in map(_method_result, dirs) if f is not None)
        else:
            raise MissingInput(f"{p} does not exist")
    out = []
    for f in files:
        try:
            data = json.loads(f.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise InputError(f"{f} is not an evaluation result (not valid JSON: {exc}); give run directories or eval/*.json files") from exc
        if not isinstance(data, dict) or "per_target" not in data:
            raise InputError(f"{f} is not an evaluation result (no per_target); give run directories or eval/*.json files")
        data["path"] = str(f)
        out.append(data)
    return out
