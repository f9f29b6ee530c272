"""The package's layering: arrows only downward through the layers of :data:`LAYERS`, and no
import cycles between its modules (function-level imports included)."""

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


#: The package's layers, bottom first: a module may import modules of its own layer or of
#: layers below it, never above. A module belongs to the layer of its longest matching prefix.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("looking.errors", "looking.config", "looking.machine"),
    ("looking.presets",),
    ("looking.env",),
    ("looking.nets", "looking.losses", "looking.optim", "looking.augment", "looking.reward", "looking.replay"),
    ("looking.d4pg",),
    ("looking.learner",),
    ("looking.evaluation.metrics",),
    ("looking.training",),
    ("looking.evaluation",),
    ("looking.analysis",),
    ("looking.experiment",),
    ("looking.bench", "looking.cli", "looking"),
)


def layer_of(module: str) -> int:
    """The index in :data:`LAYERS` of ``module``'s longest matching prefix."""
    best, depth = None, -1
    for i, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > depth:
                best, depth = i, len(prefix)
    assert best is not None, f"{module} is in no layer of LAYERS"
    return best


def upward_imports(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    """Every (module, dependency) where the dependency sits in a higher layer."""
    return sorted((m, d) for m, deps in graph.items() for d in deps if d in graph and layer_of(d) > layer_of(m))


def test_imports_only_run_downward():
    assert upward_imports(_graph()) == []


def test_the_layer_check_finds_an_upward_import():
    assert layer_of("looking.evaluation.metrics") < layer_of("looking.training.loop") < layer_of("looking.evaluation.rollouts")
    assert upward_imports({"looking.training.loop": {"looking.analysis.report"}, "looking.analysis.report": set()}) == [
        ("looking.training.loop", "looking.analysis.report")
    ]


def test_environment_imports_no_training_or_analysis_code():
    for module, deps in _graph().items():
        if module.startswith("looking.env"):
            bad = {d for d in deps if not d.startswith(("looking.env", "looking.config", "looking.errors"))}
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
