"""The unmasked-PPO benchmark (benchmarks/sb3_unmasked.py) runs end to end and measures honestly.

The measured table is in docs/sb3.md; ``--quick`` here only proves the pipeline: every
condition trains or plays, evaluates on the held-out seeds and lands in the table and the JSON.
The evaluation itself is checked in-process: the legal-moves random policy never plays an
illegal move, and the same seeds give the same episodes.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import pytest

pytest.importorskip("stable_baselines3", reason="the sb3 extra is not installed")
pytestmark = pytest.mark.sb3

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "benchmarks" / "sb3_unmasked.py"
CONDITIONS = [
    "random (all actions)",
    "random (legal moves only)",
    *(f"PPO, {rule} ({how})" for rule in ("noop", "penalty", "terminate")
      for how in ("greedy", "sampled")),
]  # fmt: skip


@pytest.fixture(scope="module")
def bench() -> Iterator[ModuleType]:
    spec = importlib.util.spec_from_file_location("sb3_unmasked", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up by name
    spec.loader.exec_module(module)
    yield module
    del sys.modules[spec.name]


@pytest.mark.slow  # trains PPO three times and plays 24 episodes: about 11 s
def test_quick_mode_reports_every_condition(tmp_path: Path) -> None:
    out = tmp_path / "unmasked.json"
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--out", str(out)],
        capture_output=True, text=True, cwd=ROOT, timeout=300, check=True,
    )  # fmt: skip
    assert "### 2048" in proc.stdout
    for name in CONDITIONS:
        assert f"| {name} | 3 |" in proc.stdout
    games = json.loads(out.read_text())["games"]
    assert list(games) == ["2048"]
    assert list(games["2048"]) == CONDITIONS
    for name, episodes in games["2048"].items():
        assert len(episodes["scores"]) == len(episodes["steps"]) == 3, name
        assert all(1 <= n <= 200 for n in episodes["steps"]), name  # the registered cap
        pairs = zip(episodes["illegal"], episodes["steps"], strict=True)
        assert all(0 <= bad <= n for bad, n in pairs), name
    assert games["2048"]["random (legal moves only)"]["illegal"] == [0, 0, 0]


def test_evaluation_is_reproducible_and_legal_random_never_errs(bench: ModuleType) -> None:
    env_id = bench.GAMES["2048"]
    first = bench.evaluate(env_id, bench.random_any(4), 2)
    again = bench.evaluate(env_id, bench.random_any(4), 2)
    assert first == again
    legal = bench.evaluate(env_id, bench.random_legal(), 2)
    assert legal.illegal == [0, 0] and legal.illegal_share == 0.0


def test_bad_sizes_are_refused(capsys: pytest.CaptureFixture[str], bench: ModuleType) -> None:
    with pytest.raises(SystemExit):
        bench.parse(["--steps", "0"])
    assert "--steps and --episodes must be >= 1" in capsys.readouterr().err


def test_rules_select_the_trained_conditions(
    capsys: pytest.CaptureFixture[str], bench: ModuleType
) -> None:
    assert bench.parse([]).rules == ["noop", "penalty", "terminate"]
    assert bench.parse(["--rules", "terminate", "penalty"]).rules == ["terminate", "penalty"]
    with pytest.raises(SystemExit):
        bench.parse(["--rules", "mask"])
    assert "invalid choice: 'mask'" in capsys.readouterr().err
