"""kill -9 of a running ``cosplay coevolve``, then a rerun: it resumes from the last
checkpoint and ends with the same result as a run that was never interrupted."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from run_helpers import clock_free

ROOT = Path(__file__).resolve().parents[2]
ARGS = [
    "--game", "2048", "--model", "tiny", "--iterations", "3", "--episodes-per-iteration", "1",
    "--checkpoint-interval", "5", "--group-size", "2", "--group-states", "2", "--lookahead", "1",
    "--max-steps", "3", "--validation-seeds", "100000", "--eval-seeds", "200000",
    "--sft-episodes", "1", "--sft-epochs", "1", "--bank-sft-episodes", "2", "--lora-r", "4",
    "--lora-alpha", "8", "--threads", "1",
]  # fmt: skip


def _coevolve(run_dir: Path) -> subprocess.Popen:
    command = [sys.executable, "-m", "cosplay_agents.cli", "coevolve", *ARGS]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen(
        [*command, "--run-dir", str(run_dir)], cwd=ROOT, env=env, text=True,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip


@pytest.mark.local
@pytest.mark.slow  # three coevolve processes (each imports torch): ~1-2 min
def test_kill_9_between_checkpoints_then_rerun_gives_the_uninterrupted_result(
    tmp_path: Path,
) -> None:
    pytest.importorskip("torch")
    whole = _coevolve(tmp_path / "whole")
    out, err = whole.communicate(timeout=600)
    assert whole.returncode == 0, err[-2000:]

    killed = _coevolve(tmp_path / "killed")
    assert killed.stderr is not None
    for line in killed.stderr:  # iteration 2 is logged after it ran, before any checkpoint
        if line.startswith("iter 2:"):
            os.kill(killed.pid, signal.SIGKILL)
            break
    killed.wait(timeout=600)
    assert killed.returncode == -signal.SIGKILL
    checkpoints = sorted(p.name for p in (tmp_path / "killed" / "checkpoints").glob("iter-*"))
    assert "iter-0003" not in checkpoints and "iter-0001" in checkpoints

    rerun = _coevolve(tmp_path / "killed")
    out_rerun, err_rerun = rerun.communicate(timeout=600)
    assert rerun.returncode == 0, err_rerun[-2000:]
    assert "resumed from iter-" in err_rerun
    assert json.loads(out_rerun) == json.loads(out)
    metrics = [json.loads((tmp_path / d / "metrics.json").read_text()) for d in ("whole", "killed")]
    assert clock_free(metrics[0]) == clock_free(metrics[1])
