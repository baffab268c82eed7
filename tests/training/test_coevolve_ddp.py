"""``cosplay coevolve`` under ``accelerate launch``: two CPU processes (gloo) train as one.

Every rank is a replica that plays the same seeded rollouts; the trainer shards each step's
batch and averages the active adapter's gradients, so rank 0's checkpoint must equal a plain
one-process run's (within float summation noise) and rank 1 writes only under ``ranks/``.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ARGS = [
    "coevolve", "--game", "2048", "--model", "tiny", "--iterations", "1",
    "--episodes-per-iteration", "1", "--group-size", "2", "--group-states", "2",
    "--lookahead", "1", "--max-steps", "3", "--validation-seeds", "100000",
    "--eval-seeds", "200000", "--sft-episodes", "1", "--sft-epochs", "1",
    "--bank-sft-episodes", "2", "--lora-r", "4", "--lora-alpha", "8", "--threads", "1",
    "--lora-dropout", "0",  # each rank draws its own dropout masks: equal only without them
]  # fmt: skip


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _start(prefix: list[str], run_dir: Path) -> subprocess.Popen[str]:
    launcher_vars = ("ACCELERATE_", "WORLD_SIZE", "RANK", "LOCAL_", "MASTER_")
    env = {k: v for k, v in os.environ.items() if not k.startswith(launcher_vars)}
    env |= {"OMP_NUM_THREADS": "1", "ACCELERATE_USE_CPU": "true"}
    return subprocess.Popen(
        [*prefix, *ARGS, "--run-dir", str(run_dir)], cwd=ROOT, env=env, text=True,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )  # fmt: skip


def _finish(proc: subprocess.Popen[str]) -> str:
    try:
        log, _ = proc.communicate(timeout=400)
    except subprocess.TimeoutExpired:
        proc.kill()
        log, _ = proc.communicate()
        pytest.fail(f"no result after 400 s (a hang?):\n{log[-6000:]}")
    assert proc.returncode == 0, log[-6000:]
    return log


@pytest.mark.local
@pytest.mark.slow  # three processes that each import torch and train: ~1-2 min on 2 cores
def test_two_processes_end_where_one_process_ends(tmp_path: Path) -> None:
    pytest.importorskip("accelerate")
    load_file = pytest.importorskip("safetensors.torch").load_file
    torch = pytest.importorskip("torch")
    launch = [sys.executable, "-m", "accelerate.commands.launch", "--multi_gpu",
              "--num_processes", "2", "--num_machines", "1", "--mixed_precision", "no",
              "--dynamo_backend", "no", "--main_process_port", str(_free_port()),
              "-m", "cosplay_agents.cli"]  # fmt: skip
    procs = [_start([sys.executable, "-m", "cosplay_agents.cli"], tmp_path / "one"),
             _start(launch, tmp_path / "two")]  # fmt: skip
    logs = [_finish(p) for p in procs]
    assert logs[1].count("cold start:") == 1  # rank 0 alone logs
    one, two = tmp_path / "one", tmp_path / "two"
    assert (two / "summary.json").is_file() and (
        two / "ranks" / "rank-1" / "summary.json"
    ).is_file()
    assert not (one / "ranks").exists()
    last, first = Path("checkpoints", "iter-0001"), Path("checkpoints", "iter-0000")
    files = sorted(p.relative_to(one / last) for p in (one / last).rglob("*.safetensors"))
    assert files, "the checkpoint has adapter weights"
    moved = 0.0
    for rel in files:
        a, b = load_file(one / last / rel), load_file(two / last / rel)
        start = load_file(one / first / rel)
        assert a.keys() == b.keys()
        for key in a:
            assert torch.allclose(a[key], b[key], atol=1e-5), (rel, key)
            moved = max(moved, float((a[key] - start[key]).abs().max()))
    assert moved > 0, "the iteration trained something"
    rows = [json.loads((d / "metrics.json").read_text()) for d in (one, two)]
    assert [r["iteration"] for r in rows[0]] == [r["iteration"] for r in rows[1]] == [0, 1]
    assert rows[0][1]["decisions"] == rows[1][1]["decisions"]
