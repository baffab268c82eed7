"""kill -9 of a running ``cosplay bench``, then a rerun: nothing lost, nothing duplicated.

The benchmark is killed three times at random moments (after at least one more episode has
been written), then run to the end; its records and trajectories must equal those of a run
that was never interrupted, and every episode must have exactly one record.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cosplay_agents.core.trajectory import read_mcap
from cosplay_agents.harness.run.records import iter_records, trajectory_path
from cosplay_agents.harness.run.runner import run_suite
from cosplay_agents.harness.suite.load import load_suite

ROOT = Path(__file__).resolve().parents[2]
SUITE = """
name = "kill"
concurrency = 3
[[agents]]
name = "tests.harness.test_runner:SlowPolicy"
label = "slow"
options = {latency = 0.01}
[games."2048"]
episodes = 14
max_steps = 25
"""


def _bench(suite: Path, run_dir: Path) -> subprocess.Popen:
    command = [sys.executable, "-m", "cosplay_agents.cli", "bench", "--suite", str(suite)]
    command += ["--run-dir", str(run_dir), "--quiet", "--no-plots"]
    return subprocess.Popen(
        command, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )


def _done(run_dir: Path) -> int:
    folder = run_dir / "records"
    return len(list(folder.glob("*.json"))) if folder.is_dir() else 0


def _strip(record: dict) -> dict:
    return {k: v for k, v in record.items() if k != "wall_seconds"}


@pytest.mark.slow  # 9-20 s: four `cosplay bench` processes on a loaded machine
def test_kill_9_then_rerun_loses_and_duplicates_nothing(tmp_path):
    suite = tmp_path / "kill.toml"
    suite.write_text(SUITE)
    run_dir = tmp_path / "killed"
    rng = random.Random(0)
    kills = 0
    while kills < 3:
        before = _done(run_dir)
        proc = _bench(suite, run_dir)
        deadline = time.monotonic() + 60
        while _done(run_dir) <= before and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(rng.uniform(0.0, 0.15))
        if proc.poll() is not None:
            break  # finished before the kill: nothing left to interrupt
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        kills += 1
    assert kills >= 2, "the benchmark finished too fast to be interrupted"
    assert _done(run_dir) < 14
    final = _bench(suite, run_dir)
    _, err = final.communicate(timeout=120)
    assert final.returncode == 0, err

    clean = tmp_path / "clean"
    run_suite(load_suite(suite), clean)
    killed = [_strip(r) for r in iter_records(run_dir)]
    expected = [_strip(r) for r in iter_records(clean)]
    assert len(killed) == 14 and len({r["episode_id"] for r in killed}) == 14
    assert killed == expected
    for record in expected:
        episode = record["episode_id"]
        assert read_mcap(trajectory_path(run_dir, episode)) == read_mcap(
            trajectory_path(clean, episode)
        )
