"""The package's layering: no import cycles between its modules (function-level imports included)."""

from __future__ import annotations

import ast
import shutil
import subprocess
from pathlib import Path

import pytest

import looking

SRC = Path(looking.__file__).parent


def _graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for path in SRC.rglob("*.py"):
        parts = path.with_suffix("").relative_to(SRC.parent).parts
        module = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        deps = graph.setdefault(module, set())
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("looking.") and node.level == 0:
                deps.add(node.module)
            elif isinstance(node, ast.Import):
                deps.update(a.name for a in node.names if a.name.startswith("looking."))
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle, or None (depth-first search with colours)."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == 1:
                return stack[stack.index(dep) :] + [dep]
            if dep in graph and state.get(dep) is None:
                found = visit(dep)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if state.get(node) is None:
            found = visit(node)
            if found:
                return found
    return None


def test_no_import_cycles():
    graph = _graph()
    assert "looking.training" in graph and "looking.env.gym" in graph
    assert _cycle(graph) is None, " -> ".join(_cycle(graph) or [])


def test_the_cycle_finder_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_environment_imports_no_training_or_analysis_code():
    for module, deps in _graph().items():
        if module.startswith("looking.env"):
            bad = {d for d in deps if not d.startswith(("looking.env", "looking.config"))}
            assert not bad, (module, bad)


def test_only_the_cli_and_the_benchmarks_import_the_benchmarks():
    """Benchmarks sit above the runtime: a run never needs the bench package (what both need,
    such as ``looking.machine``, lives below both)."""
    for module, deps in _graph().items():
        if not module.startswith(("looking.bench", "looking.cli")):
            bad = {d for d in deps if d.startswith("looking.bench")}
            assert not bad, (module, bad)


def test_git_keeps_everything_under_docs():
    """Results committed under docs/ (run files, kept policies) are never dropped by an ignore
    pattern meant for the top-level run directories (``runs/`` once matched
    docs/results/cpu-paper/runs/ and two kept policies silently never landed)."""
    root = SRC.parent.parent
    if shutil.which("git") is None or not (root / ".git").exists():
        pytest.skip("not a git checkout")
    probes = ["docs/results/x/runs/ours-s4/checkpoints/c.pt", "docs/results/x/logs/a.txt", "docs/figures/build/f.png"]
    out = subprocess.run(["git", "check-ignore", "--no-index", *probes], cwd=root, capture_output=True, text=True)
    assert out.stdout.strip() == "", f"git ignores files under docs/: {out.stdout.split()}"
    assert subprocess.run(["git", "check-ignore", "-q", "--no-index", "runs/r/x"], cwd=root).returncode == 0, "runs/ at the top is ignored"
