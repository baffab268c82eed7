"""The import graph: every module imports on its own, layers point down, no cycles.

DESIGN.md fixes the layers of ``cosplay_agents`` (core at the bottom, then baselines, llm,
skills, decision, harness, training and the explorer, and the CLI on top) and says
``cosplay_envs`` never imports ``cosplay_agents``. These tests read the real source, so a new
import that breaks the layering, closes a cycle or hides inside a function without a reason
fails here.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("cosplay_envs", "cosplay_agents")

#: Which layers each layer may import (its own included).
ALLOWED: dict[str, frozenset[str]] = {
    "envs": frozenset({"envs"}),
    "core": frozenset({"envs", "core"}),
    "baselines": frozenset({"envs", "core", "baselines"}),
    "llm": frozenset({"envs", "core", "llm"}),
    "skills": frozenset({"envs", "core", "skills"}),
    "decision": frozenset({"envs", "core", "llm", "skills", "decision"}),
    "harness": frozenset({"envs", "core", "baselines", "llm", "skills", "decision", "harness"}),
    "training": frozenset(
        {"envs", "core", "baselines", "llm", "skills", "decision", "harness", "training"}
    ),
    # The explorer reads run folders through the harness; only the CLI imports it.
    "explorer": frozenset(
        {"envs", "core", "baselines", "llm", "skills", "decision", "harness", "explorer"}
    ),
    "cli": frozenset(
        {
            "envs",
            "core",
            "baselines",
            "llm",
            "skills",
            "decision",
            "harness",
            "training",
            "explorer",
            "cli",
        }
    ),
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES: dict[str, Path] = {
    _module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))
}


def _layer(module: str) -> str:
    parts = module.split(".")
    if parts[0] == "cosplay_envs":
        return "envs"
    if len(parts) == 1:  # cosplay_agents/__init__: re-exports the ground floor
        return "core"
    if parts[1] in ("cli",):
        return "cli"
    return parts[1]


def _targets(module: str, node: ast.Import | ast.ImportFrom) -> list[str]:
    """Project modules an import statement loads (a ``from pkg import sub`` names ``pkg.sub``)."""
    if isinstance(node, ast.Import):
        names = [alias.name for alias in node.names]
    else:
        assert not node.level, f"{module}: the project uses absolute imports only"
        base = node.module or ""
        names = []
        for alias in node.names:
            full = f"{base}.{alias.name}"
            names.append(full if full in MODULES else base)
    return [n for n in names if n.split(".")[0] in PACKAGES and n in MODULES]


def _top_level_imports(module: str) -> set[str]:
    """Modules ``module`` imports outside functions, type-only (``TYPE_CHECKING``) ones included.

    A type-only import is no run-time cycle, but it is a dependency all the same: counting it
    keeps two modules from leaning on each other through their annotations.
    """
    tree = ast.parse(MODULES[module].read_text())
    found: set[str] = set()

    def visit(body: list[ast.stmt]) -> None:
        for node in body:
            if isinstance(node, ast.Import | ast.ImportFrom):
                found.update(_targets(module, node))
            elif isinstance(node, ast.If):
                visit(node.body)
                visit(node.orelse)
            elif isinstance(node, ast.Try):
                visit(node.body)
                for handler in node.handlers:
                    visit(handler.body)
                visit(node.orelse)
                visit(node.finalbody)

    visit(tree.body)
    found.discard(module)
    return found


GRAPH = {m: _top_level_imports(m) for m in MODULES}


def test_no_module_level_import_cycle() -> None:
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []
    cycles: list[list[str]] = []

    def walk(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for dep in sorted(GRAPH[m]):
            if state.get(dep) == 1:
                cycles.append([*stack[stack.index(dep) :], dep])
            elif dep not in state:
                walk(dep)
        stack.pop()
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            walk(m)
    assert cycles == []


def test_layers_import_downwards_only() -> None:
    wrong = [
        f"{m} ({_layer(m)}) imports {dep} ({_layer(dep)})"
        for m, deps in sorted(GRAPH.items())
        for dep in sorted(deps)
        if _layer(dep) not in ALLOWED[_layer(m)]
    ]
    assert wrong == []


def _function_level_imports(module: str) -> list[tuple[int, str]]:
    path = MODULES[module]
    lines = path.read_text().splitlines()
    tree = ast.parse("\n".join(lines))
    out = []
    for fn in ast.walk(tree):
        if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        for node in ast.walk(fn):
            if isinstance(node, ast.Import | ast.ImportFrom):
                here = lines[node.lineno - 1]
                above = lines[node.lineno - 2] if node.lineno > 1 else ""
                if "#" not in here and not above.strip().startswith("#"):
                    out.append((node.lineno, here.strip()))
    return out


def test_imports_inside_functions_state_their_reason() -> None:
    """A deferred import (torch, an optional extra) carries a comment saying why."""
    silent = {
        f"{MODULES[m].relative_to(ROOT)}:{line}: {text}"
        for m in MODULES
        for line, text in _function_level_imports(m)
    }
    assert sorted(silent) == []


def _import_alone(module: str) -> tuple[str, int, str]:
    proc = subprocess.run(
        [sys.executable, "-W", "error::DeprecationWarning", "-c", f"import {module}"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    return module, proc.returncode, proc.stderr[-2000:]


@pytest.mark.slow
def test_every_module_imports_alone_in_a_fresh_process() -> None:
    """No module depends on another having been imported first (a hidden cycle or order)."""
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(_import_alone, sorted(MODULES)))
    failed = [f"{m}: {err}" for m, rc, err in results if rc != 0]
    assert failed == []
