"""Harness memory: peak RSS of a 1,000-episode smoke run against a 100-episode one.

Records and trajectories stream to disk and specs are generated lazily, so peak memory should
not grow with the number of episodes. Each size runs in a fresh subprocess (peak RSS is per
process). Target: the 1,000-episode peak within 10% of the 100-episode one.

    python benchmarks/harness_memory.py [--small 100] [--large 1000]
"""

from __future__ import annotations

import argparse
import subprocess
import sys

CHILD = """
import resource, sys, tempfile
from cosplay_agents.harness.run.runner import run_suite
from cosplay_agents.harness.suite.load import parse_suite
n = int(sys.argv[1])
suite = parse_suite({"name": "mem", "agents": ["random"], "concurrency": 8,
                     "games": {"2048": {"episodes": n, "max_steps": 20}}})
with tempfile.TemporaryDirectory() as run_dir:
    summary = run_suite(suite, run_dir)
    assert summary.ran == n and summary.failed == 0
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def peak_kib(episodes: int) -> int:
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(episodes)], check=True, capture_output=True, text=True
    )
    return int(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--small", type=int, default=100)
    parser.add_argument("--large", type=int, default=1000)
    args = parser.parse_args()
    small, large = peak_kib(args.small), peak_kib(args.large)
    print(f"peak RSS {args.small:>5} episodes: {small / 1024:8.1f} MiB")
    print(f"peak RSS {args.large:>5} episodes: {large / 1024:8.1f} MiB")
    print(f"ratio large / small: {large / small:.3f} (target <= 1.10)")


if __name__ == "__main__":
    main()
