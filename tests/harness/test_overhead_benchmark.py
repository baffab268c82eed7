"""The harness-overhead benchmark runs end to end and prints one row per concurrency.

Its figures mean little on a shared test machine (docs/harness.md has the measured ones); what
this pins is that the script still runs against today's runner and that its steady rate is
read from the decisions of the measured run only.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_the_overhead_benchmark_prints_a_row_per_concurrency() -> None:
    out = subprocess.run(
        [sys.executable, "benchmarks/harness_overhead.py", "--concurrency", "1", "4",
         "--steps", "5", "--latency", "0.01"],
        cwd=ROOT, capture_output=True, text=True, timeout=300, check=True,
    ).stdout  # fmt: skip
    rows = [line.split() for line in out.splitlines() if line.split()[:1] in (["1"], ["4"])]
    assert [row[0] for row in rows] == ["1", "4"]
    for row in rows:
        ratio, steady = float(row[3].rstrip("%")), float(row[6].rstrip("%"))
        assert 0 < ratio <= 101 and 0 < steady <= 110  # the ideal is C / L; timers overshoot
