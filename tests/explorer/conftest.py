"""Shared fixtures of the explorer tests: two real benchmark runs, a co-evolution layout, one
site built from them, and one headless Chromium (session-scoped: built once, ~10 s).

Run A: the scripted baseline and the decision agent on the fake LLM server (2048, Avalon,
and Super Mario where its extra is installed), with a skill bank built from its scripted 2048
trajectories (seeded, so the bank is the same every time). Run B: the same suite with
another reply script and a smaller step cap, so the comparison has pairs, unpaired episodes
and settings that differ. The co-evolution layout holds the bank at two checkpointed
iterations and rollouts without records.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
from explorer_site import CHROMIUM, MARIO

from cosplay_agents.core.trajectory import iter_trajectories
from cosplay_agents.decision import factory
from cosplay_agents.explorer import build_site
from cosplay_agents.harness.run.runner import run_suite
from cosplay_agents.harness.suite.load import parse_suite
from cosplay_agents.skills import SkillBankAgent
from cosplay_agents.skills.bank import SkillBank

#: Replies of the fake server, cycled: a good one, then one no rule can read (a fallback).
SCRIPT_A = ["INTENTION: [MERGE] keep the big tile in a corner\nACTION: 1", "I am not sure."]
SCRIPT_B = ["INTENTION: [SURVIVE] stay alive\nACTION: 2"]


def _suite(script: list[str], max_steps: int, seeds: int) -> Any:
    games: dict[str, Any] = {
        "2048": {"episodes": seeds, "max_steps": max_steps},
        "avalon": {"episodes": 1, "seats": ["player_0"], "opponents": "random", "max_steps": 12},
    }
    if MARIO:
        games["mario"] = {"episodes": 1, "max_steps": 4}
    options = {"llm": "fake", "constrained": False, "backend_options": {"script": script}}
    return parse_suite(
        {
            "name": "explore",
            "concurrency": 4,
            "agents": [
                "scripted",
                {"name": "cosplay", "label": "cosplay (fake LLM)", "options": options},
            ],
            "games": games,
        }
    )


def _run(folder: Path, script: list[str], max_steps: int, seeds: int) -> Path:
    try:
        run_suite(_suite(script, max_steps, seeds), folder)
    finally:
        factory.close_shared_backends()
    return folder


def _bank(trajectories: list[Any], updates: int) -> SkillBank:
    bank = SkillBank()
    agent = SkillBankAgent(bank)
    size = max(1, len(trajectories) // updates)
    for start in range(0, len(trajectories), size):
        agent.update(trajectories[start : start + size])
    return bank


def _scripted_2048(run: Path) -> list[Any]:
    """The scripted baseline's 2048 trajectories: seeded, so the bank built on them is fixed
    (the fake server's replies interleave across concurrent episodes; its agent's are not)."""
    return [
        t
        for t in iter_trajectories(run / "trajectories")
        if t.game == "2048" and t.agents.get("player") == "scripted"
    ]


def _coevolve(folder: Path, source: Path) -> Path:
    """A co-evolution run's layout (config, metrics, banks per iteration, rollouts)."""
    trajectories = _scripted_2048(source)
    (folder / "checkpoints").mkdir(parents=True)
    for iteration in (0, 1):
        rollouts = folder / "rollouts" / f"iter-{iteration:04d}"
        rollouts.mkdir(parents=True)
        for path in sorted((source / "trajectories").glob("*2048*.mcap"))[iteration::2]:
            shutil.copy(path, rollouts / path.name)
        checkpoint = folder / "checkpoints" / f"iter-{iteration:04d}"
        checkpoint.mkdir()
        _bank(trajectories[: 2 + iteration], iteration + 1).save(checkpoint / "bank.json")
    (folder / "config.json").write_text(json.dumps({"game": "2048", "model": "tiny"}))
    metrics = [
        {"iteration": 0, "validation_return": 10.0, "bank_skills": 0},
        {"iteration": 1, "validation_return": 12.5, "fallback_rate": 0.25, "bank_skills": 1},
    ]
    (folder / "metrics.json").write_text(json.dumps(metrics))
    return folder


@pytest.fixture(scope="session")
def runs(tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    """The run folders (built once per session)."""
    root = tmp_path_factory.mktemp("explorer-runs")
    a = _run(root / "run-a", SCRIPT_A, max_steps=12, seeds=3)
    b = _run(root / "run-b", SCRIPT_B, max_steps=10, seeds=2)
    (a / "skills").mkdir()
    _bank(_scripted_2048(a), 2).save(a / "skills" / "2048.json")
    return SimpleNamespace(a=a, b=b, coevolve=_coevolve(root / "cv", a))


@pytest.fixture(scope="session")
def site(runs: SimpleNamespace, tmp_path_factory: pytest.TempPathFactory) -> Any:
    """The site of run A compared with run B."""
    return build_site(runs.a, tmp_path_factory.mktemp("site") / "out", compare=[runs.b])


@pytest.fixture(scope="session")
def coevolve_site(runs: SimpleNamespace, tmp_path_factory: pytest.TempPathFactory) -> Any:
    """The site of the co-evolution layout."""
    return build_site(runs.coevolve, tmp_path_factory.mktemp("cv-site") / "out")


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    """One headless system Chromium per test module (never a downloaded browser).

    Module-scoped, not session-scoped: Playwright's sync API keeps an asyncio loop running in
    the main thread while it is open, and every later test that calls ``asyncio.run`` (the
    harness, the LLM clients) would fail with "cannot be called from a running event loop".
    """
    if CHROMIUM is None:
        pytest.skip("no system chromium (apt-get install chromium); .ci/run installs it")
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="playwright missing: pip install 'cosplay[explore]'"
    )
    with sync_api.sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield chromium
        chromium.close()


@pytest.fixture(scope="session")
def shots(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Where the browser tests save screenshots ($COSPLAY_EXPLORER_SHOTS to keep them)."""
    keep = os.environ.get("COSPLAY_EXPLORER_SHOTS")
    folder = Path(keep) if keep else tmp_path_factory.mktemp("explorer-shots")
    folder.mkdir(parents=True, exist_ok=True)
    return folder
