"""The learning benchmark's reduced mode runs end to end (CI keeps its pipeline working).

The targets (SFT below 10% fallbacks, SFT > base, SFT+GRPO > SFT) are for the full run on the
embedded model, recorded in docs/training.md; the reduced mode on the tiny random model only
proves every stage runs and the report has every row.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: The benchmark is a package, run as a module from the repository root (``cwd=ROOT``).
BENCHMARK = [sys.executable, "-m", "benchmarks.learning"]


@pytest.mark.local
@pytest.mark.slow
def test_quick_mode_reports_every_condition(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    out = tmp_path / "learning.json"
    proc = subprocess.run(
        [*BENCHMARK, "--quick", "--model", "tiny", "--episode-seeds", "2", "--out", str(out)],
        capture_output=True, text=True, cwd=ROOT, timeout=600, check=True,
    )  # fmt: skip
    for row in ("| base |", "| sft |", "| sft+grpo |", "| random (reference) |",
                "| first legal move (reference) |", "| board imitation (reference) |",
                "| teacher (reference) |", "| coevolve |", "| sft - base |",
                "| sft+grpo - sft |", "| coevolve - sft+grpo |"):  # fmt: skip
        assert row in proc.stdout
    results = json.loads(out.read_text())["results"]
    assert len(results["base"]["scores"]) == len(results["sft+grpo"]["scores"]) == 6
    assert results["teacher (reference)"]["scores"] == [1.0] * 6  # the teacher's own move
    assert 0.0 <= results["sft"]["fallback_rate"] <= 1.0
    # a reply the agent replaced is the first-legal-move rule's move, scored as that reference
    first_legal = results["first legal move (reference)"]["scores"]
    for name in ("base", "sft", "sft+grpo"):
        row = results[name]
        assert sum(row["fallbacks"]) == round(row["fallback_rate"] * 6)
        for score, fell, rule in zip(row["scores"], row["fallbacks"], first_legal, strict=True):
            assert not fell or score == rule
    assert len(results["board imitation (reference)"]["scores"]) == 6
    assert results["sft"]["skill_selections"] == 0  # no bank: no skill is ever chosen
    assert results["coevolve"]["skill_fallbacks"] <= results["coevolve"]["skill_selections"]
    assert "skill-choice fallbacks" in proc.stdout and "| none asked |" in proc.stdout
    assert results["sft+grpo"]["grpo"][0]["groups"] == 2
    # the co-evolution condition is `cosplay coevolve` itself: its run folder and best checkpoint
    coevolve = results["coevolve"]
    assert len(coevolve["scores"]) == 6
    assert (Path(coevolve["run_dir"]) / "summary.json").is_file()
    assert [row["iteration"] for row in coevolve["iterations"]] == [0, 1]
    # the whole-episode table: every condition on the same 2 seeds, 4 decisions each
    assert "Whole episodes: 2 held-out seeds" in proc.stdout
    for name in ("base", "sft", "sft+grpo", "coevolve"):
        assert results[name]["episodes"]["decisions"] == 8


@pytest.mark.local
@pytest.mark.slow
def test_reuse_takes_measured_conditions_and_refuses_other_states(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    script = [*BENCHMARK, "--quick", "--model", "tiny"]
    first = tmp_path / "first.json"
    subprocess.run([*script, "--conditions", "base", "--out", str(first)], cwd=ROOT,
                   capture_output=True, text=True, timeout=600, check=True)  # fmt: skip
    second = tmp_path / "second.json"
    proc = subprocess.run(
        [*script, "--conditions", "base,sft", "--reuse", str(first), "--out", str(second)],
        cwd=ROOT, capture_output=True, text=True, timeout=600, check=True,
    )  # fmt: skip
    earlier, later = (json.loads(p.read_text())["results"] for p in (first, second))
    assert later["base"]["scores"] == earlier["base"]["scores"]
    assert later["base"]["reused"] == "first.json"
    assert "| sft - base |" in proc.stdout and "first.json |" in proc.stdout
    # a condition trained with other settings is trained and measured again, not reused
    third = tmp_path / "third.json"
    proc = subprocess.run(
        [*script, "--conditions", "base,sft", "--decision-weight", "3", "--reuse", str(second),
         "--out", str(third)],
        cwd=ROOT, capture_output=True, text=True, timeout=600, check=True,
    )  # fmt: skip
    again = json.loads(third.read_text())["results"]
    assert again["base"]["reused"] == "second.json" and "reused" not in again["sft"]
    assert "not reusing sft, trained with other settings ['decision_weight']" in proc.stderr
    other = subprocess.run(
        [*script, "--max-prompt-tokens", "1024", "--reuse", str(first)],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert other.returncode != 0 and "other state settings ['max_prompt_tokens']" in other.stderr
