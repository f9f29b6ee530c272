"""A results page's claims table, computed from its committed files (``looking report --claims``).

A manifest (JSON, beside the raw files; e.g. ``docs/results/cpu-paper/claims.json``) lists the
page's claims, each with its kind, the files behind it and the targets it is judged on. For
every claim this module counts the units (seeds, or seed-target pairs) on which it holds and
says how it knows: *recomputed* where the files keep the per-episode values behind the test
(evaluations, Table 1 rows, behaviours files with their ``inputs``, time-to-effect points with
their ``episodes``), *read* where a file keeps only the test's summary (files written before
2026-12-23). A Table 1 pair whose episodes differ is *refused*, never paired.

Kinds:

* ``learns``: time-to-effect files; a seed holds when some point passes on every target.
* ``behaviour``: behaviours files and ``behaviour`` (``finding_the_hand``, ``framing``,
  ``swapped_target``, ``sidestepping``); per seed and target.
* ``viewpoints``: behaviours files; per seed, the pair of targets.
* ``fovea_pull``: ``pairs`` of evaluations ``[left, right]`` with ``offsets``; per pair and target.
* ``table1_step``: Table 1 directories (one per seed, holding ``METHOD.json``) and ``upper``,
  ``lower``: the paired step upper − lower > 0 at p < 0.05, per seed and target.
* ``oracle_gap``: Table 1 directories; Ours − Oracle no larger than the paper's gap (its
  Table 1, foveal), per seed and target.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from looking.analysis import behaviours as bh
from looking.analysis.table import PAPER_TABLE1, neighbour_steps
from looking.config import PAPER_TARGETS
from looking.errors import InputError, MissingInput

KINDS = ("learns", "behaviour", "viewpoints", "fovea_pull", "table1_step", "oracle_gap")


def _load(root: Path, name: str) -> dict[str, Any]:
    path = root / name
    if not path.exists():
        raise MissingInput(f"{path} (named in the claims manifest) does not exist")
    return json.loads(path.read_text())


def _learns(root: Path, claim: dict[str, Any]) -> list[dict[str, Any]]:
    units = []
    for name in claim["files"]:
        scan = _load(root, name)
        judged = claim.get("targets") or scan.get("targets")
        passing = [p for p in scan["points"] if all(p["per_target"][t]["passes"] for t in (judged or p["per_target"]))]
        per_episode = all("episodes" in rec for p in scan["points"] for rec in p["per_target"].values())
        units.append({"unit": name, "holds": bool(passing), "evidence": "recomputed" if per_episode else "read"})
    return units


def _behaviours_file(root: Path, name: str) -> tuple[dict[str, Any], str]:
    """A behaviours file and how its tests are known: recomputed from its inputs, or read."""
    data = _load(root, name)
    if "inputs" not in data:
        return data, "read"
    again = bh.run_behaviours({role: {"per_target": recs} for role, recs in data["inputs"].items()})
    return again, "recomputed"


def _behaviour(root: Path, claim: dict[str, Any]) -> list[dict[str, Any]]:
    units = []
    for name in claim["files"]:
        data, evidence = _behaviours_file(root, name)
        for target in claim["targets"]:
            test = data["per_target"][target].get(claim["behaviour"])
            units.append({"unit": f"{name}: {target}", "holds": bool(test and test["holds"]), "evidence": evidence})
    return units


def _viewpoints(root: Path, claim: dict[str, Any]) -> list[dict[str, Any]]:
    units = []
    key = " vs ".join(claim["targets"])
    for name in claim["files"]:
        data, evidence = _behaviours_file(root, name)
        units.append({"unit": name, "holds": bool(data["viewpoints"][key]["holds"]), "evidence": evidence})
    return units


def _fovea_pull(root: Path, claim: dict[str, Any]) -> list[dict[str, Any]]:
    units = []
    left_offset, right_offset = claim["offsets"]
    for left_name, right_name in claim["pairs"]:
        left, right = _load(root, left_name), _load(root, right_name)
        for target in claim["targets"]:
            test = bh.fovea_pull(left["per_target"][target], right["per_target"][target], left_offset, right_offset)
            units.append({"unit": f"{left_name} | {right_name}: {target}", "holds": test["holds"], "evidence": "recomputed"})
    return units


def _table1_rows(root: Path, directory: str, methods: tuple[str, ...]) -> list[dict[str, Any]]:
    return [_load(root, f"{directory}/{m}.json") for m in methods]


def _paired_step(root: Path, directory: str, upper: str, lower: str, target: str) -> tuple[dict[str, Any], Any]:
    """A unit for one seed's Table 1 step ``upper`` − ``lower`` on ``target``, and the step
    (None when the rows' episodes differ: the unit says why)."""
    rows = _table1_rows(root, directory, (upper, lower))
    only = [{**r, "per_target": {target: r["per_target"][target]}} for r in rows]
    unit: dict[str, Any] = {"unit": f"{directory}: {target}"}
    try:
        (step,) = neighbour_steps(only)
    except InputError as error:
        return {**unit, "holds": False, "evidence": "refused", "why": str(error)}, None
    return {**unit, "evidence": "recomputed", "test": {k: step.test[k] for k in ("mean_diff", "p", "n")}}, step


def _table1_step(root: Path, claim: dict[str, Any]) -> list[dict[str, Any]]:
    units = []
    for directory in claim["dirs"]:
        for target in claim["targets"]:
            unit, step = _paired_step(root, directory, claim["upper"], claim["lower"], target)
            units.append(unit if step is None else {**unit, "holds": step.holds})
    return units


def _oracle_gap(root: Path, claim: dict[str, Any]) -> list[dict[str, Any]]:
    ours_row, oracle_row = PAPER_TABLE1["Ours (f)"], PAPER_TABLE1["Oracle (f)"]
    units = []
    for directory in claim["dirs"]:
        for target in claim["targets"]:
            k = PAPER_TARGETS.index(target)
            paper_gap = ours_row[k][0] - oracle_row[k][0]
            unit, step = _paired_step(root, directory, "ours", "oracle", target)
            units.append(unit if step is None else {**unit, "holds": float(step.test["mean_diff"]) <= paper_gap, "paper_gap": paper_gap})
    return units


_COUNTERS = {
    "learns": _learns,
    "behaviour": _behaviour,
    "viewpoints": _viewpoints,
    "fovea_pull": _fovea_pull,
    "table1_step": _table1_step,
    "oracle_gap": _oracle_gap,
}


def verdict(units: list[dict[str, Any]]) -> str:
    """Over the units that could be tested (a refused pair is not a result): **holds** (every
    one), **does not hold** (none), holds on k of n; **not tested** when every unit was refused."""
    tested = [u for u in units if u["evidence"] != "refused"]
    k, n = sum(u["holds"] for u in tested), len(tested)
    if n == 0:
        return "**not tested**: the rows' episodes differ"
    if k == n:
        return "**holds**"
    if k == 0:
        return "**does not hold**"
    return f"holds on {k} of {n}"


def compute_claims(manifest: Path) -> dict[str, Any]:
    """Every claim of ``manifest`` with its units, verdict and evidence; paths in the manifest
    are relative to its directory."""
    manifest = Path(manifest)
    if not manifest.exists():
        raise MissingInput(f"{manifest} does not exist; give a claims manifest (docs/results/cpu-paper/claims.json)")
    spec = json.loads(manifest.read_text())
    root = manifest.parent
    claims = []
    for claim in spec["claims"]:
        if claim.get("kind") not in KINDS:
            raise InputError(f"{manifest}: claim {claim.get('claim')!r} has kind {claim.get('kind')!r}; allowed {', '.join(KINDS)}")
        units = _COUNTERS[claim["kind"]](root, claim)
        evidence = sorted({u["evidence"] for u in units})
        claims.append({"claim": claim["claim"], "unit": claim["unit"], "verdict": verdict(units), "units": units, "evidence": evidence})
    return {"manifest": str(manifest), "title": spec.get("title", ""), "claims": claims}


def _evidence(units: list[dict[str, Any]]) -> str:
    counts: dict[str, int] = {}
    for u in units:
        counts[u["evidence"]] = counts.get(u["evidence"], 0) + 1
    words = {"recomputed": "recomputed from per-episode values", "read": "read from summaries", "refused": "refused: episodes differ"}
    return "; ".join(f"{n} {words[e]}" for e, n in sorted(counts.items()))


def claims_markdown(result: dict[str, Any]) -> str:
    """The claims table: claim, verdict, how many units hold, and how each is known."""
    lines = ["| the paper's claim | here | count | evidence |", "|---|---|---|---|"]
    for c in result["claims"]:
        tested = [u for u in c["units"] if u["evidence"] != "refused"]
        k = sum(u["holds"] for u in tested)
        lines.append(f"| {c['claim']} | {c['verdict']} | {k} of {len(tested)} {c['unit']} | {_evidence(c['units'])} |")
    return "\n".join(lines) + "\n"
