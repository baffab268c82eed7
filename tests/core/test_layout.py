"""The tree is grouped by idea: a folder per game, training and the harness by job.

DESIGN.md and ``docs/architecture.md`` describe this layout; these tests keep the old flat one
from growing back (a game spread over three folders, a size-cut ``suite_*.py`` family, the
deprecated aliases of a 0.x package).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from cosplay_envs.catalog import GAMES

ROOT = Path(__file__).resolve().parents[2]
ENVS = ROOT / "cosplay_envs"
AGENTS = ROOT / "cosplay_agents"

#: The folder of each game in the game table (``2048``'s key is not an identifier).
GAME_FOLDERS = {"twenty48", "candy", "tetris", "mario", "avalon", "diplomacy"}


def test_every_game_is_one_folder_with_its_env() -> None:
    folders = {p.parent.name for p in ENVS.glob("*/env.py")}
    assert folders == GAME_FOLDERS
    assert len(GAMES) == len(GAME_FOLDERS)
    assert not (ENVS / "games").exists()
    assert sorted(p.name for p in ENVS.glob("*_env.py")) == []


@pytest.mark.parametrize(
    ("package", "jobs"),
    [
        (AGENTS / "training", {"optim", "credit", "rollout", "evaluate"}),
        (AGENTS / "harness", {"suite", "run", "report"}),
    ],
)
def test_training_and_harness_hold_their_jobs(package: Path, jobs: set[str]) -> None:
    subpackages = {p.parent.name for p in package.glob("*/__init__.py")}
    assert subpackages == jobs


@pytest.mark.parametrize(
    "alias",
    [
        "cosplay_agents/policy.py",
        "cosplay_agents/atomic.py",
        "cosplay_agents/trajectory.py",
        "cosplay_agents/llm/protocol.py",
        "cosplay_agents/skills/backend.py",
        "cosplay_envs/diplomacy_engine.py",
    ],
)
def test_the_deprecated_aliases_are_gone(alias: str) -> None:
    assert not (ROOT / alias).exists()


def _add_argument_calls(path: Path) -> int:
    tree = ast.parse(path.read_text())
    return sum(
        isinstance(node, ast.Call)
        and isinstance(node.func, ast.Attribute)
        and node.func.attr == "add_argument"
        for node in ast.walk(tree)
    )


def test_training_derives_its_flags_from_its_config() -> None:
    """``cosplay coevolve``'s flags come from ``CoevolveConfig``'s fields, not a wall."""
    calls = {
        str(p.relative_to(ROOT)): _add_argument_calls(p)
        for p in sorted((AGENTS / "training").rglob("*.py"))
    }
    assert {path: n for path, n in calls.items() if n > 8} == {}
