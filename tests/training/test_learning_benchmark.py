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


@pytest.mark.local
@pytest.mark.slow
def test_quick_mode_reports_every_condition(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    out = tmp_path / "learning.json"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "learning.py"), "--quick", "--model", "tiny",
         "--out", str(out)],
        capture_output=True, text=True, cwd=ROOT, timeout=600, check=True,
    )  # fmt: skip
    for row in ("| base |", "| sft |", "| sft+grpo |", "| random (reference) |",
                "| teacher (reference) |", "| sft - base |", "| sft+grpo - sft |"):  # fmt: skip
        assert row in proc.stdout
    results = json.loads(out.read_text())["results"]
    assert len(results["base"]["scores"]) == len(results["sft+grpo"]["scores"]) == 6
    assert results["teacher (reference)"]["scores"] == [1.0] * 6  # the teacher's own move
    assert 0.0 <= results["sft"]["fallback_rate"] <= 1.0
    assert results["sft+grpo"]["grpo"][0]["groups"] == 2
