"""Data-parallel GRPO: two CPU processes (gloo) under ``accelerate launch`` equal one process.

The slow test runs ``benchmarks/grpo_distributed.py`` twice on the tiny random model: once as a
plain process (the one-process reference) and once under ``accelerate launch`` with two
processes on the CPU (``--multi_gpu`` picks accelerate's torchrun launcher, the one that starts
several local processes; ``ACCELERATE_USE_CPU`` makes them CPU processes over gloo). Three
steps train ``action_taking``, ``skill_retrieval`` and ``action_taking`` again (the last with a
single sample, so one rank's shard is empty); the other three adapters never train.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from cosplay_agents.training.optim.distributed import DataParallel, shard_indices

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "benchmarks" / "grpo_distributed.py"
#: lr 5e-4 (10x the default) so the steps move the weights ~100x the tolerance; two epochs so
#: the second sees a ratio != 1; minibatch 2 so pieces are padded; dropout 0 (the script's
#: default) because each rank draws its own dropout masks. (The two runs differ by float
#: rounding of a different summation order, which AdamW's second step magnifies where a
#: gradient changes sign: measured 3e-6 at lr 5e-4, 7e-6 at 1e-3, 8e-4 at 1e-2.)
ARGS = ["--lr", "5e-4", "--epochs", "2", "--minibatch", "2", "--prompts", "4", "--group", "4",
        "--tokens", "10", "--single-last", "--check-guard"]  # fmt: skip
TRAINED = ("action_taking", "skill_retrieval")
UNTRAINED = ("segmentation", "contract", "curator")
ATOL = 1e-5


def test_shards_partition_the_batch_longest_first_to_the_lightest() -> None:
    lengths = [5, 9, 3, 9, 1, 4]
    # 9 (1) -> r0, 9 (3) -> r1, 5 (0) -> r0, 4 (5) -> r1, 3 (2) -> r1 (13 < 14), 1 (4) -> r0
    assert shard_indices(lengths, 2, 0) == [0, 1, 4]
    assert shard_indices(lengths, 2, 1) == [2, 3, 5]
    assert shard_indices(lengths, 1, 0) == list(range(6))
    three = [shard_indices(lengths, 3, r) for r in range(3)]
    assert sorted(i for part in three for i in part) == list(range(6))
    assert shard_indices([7], 2, 1) == []  # fewer samples than processes: an empty shard
    with pytest.raises(ValueError, match="rank must be in 0..1 for 2 process"):
        shard_indices(lengths, 2, 2)


def test_one_process_environment_means_no_data_parallel(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    assert DataParallel.from_environment() is None
    monkeypatch.setenv("WORLD_SIZE", "1")  # `accelerate launch --num_processes 1`, torchrun -n 1
    assert DataParallel.from_environment() is None


@pytest.mark.parametrize(
    ("var", "name"), [("ACCELERATE_USE_FSDP", "FSDP"), ("ACCELERATE_USE_DEEPSPEED", "DeepSpeed")]
)
def test_engines_other_than_ddp_are_refused(
    monkeypatch: pytest.MonkeyPatch, var: str, name: str
) -> None:
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv(var, "true")
    with pytest.raises(ValueError, match=f"{name} .* is not supported: launch with"):
        DataParallel.from_environment()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _start(cmd: list[str], out: Path) -> subprocess.Popen[str]:
    launcher_vars = ("ACCELERATE_", "WORLD_SIZE", "RANK", "LOCAL_", "MASTER_")
    env = {k: v for k, v in os.environ.items() if not k.startswith(launcher_vars)}
    env |= {"OMP_NUM_THREADS": "1", "ACCELERATE_USE_CPU": "true"}
    return subprocess.Popen(cmd + ["--out", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, cwd=ROOT, env=env)  # fmt: skip


def _finish(proc: subprocess.Popen[str], out: Path) -> tuple[dict[str, Any], float]:
    """Wait (a hang fails after 300 s instead of blocking CI) and read ``stats.json``."""
    started = time.perf_counter()
    try:
        log, _ = proc.communicate(timeout=300)
    except subprocess.TimeoutExpired:
        proc.kill()
        log, _ = proc.communicate()
        pytest.fail(f"no result after 300 s (a hang?):\n{log[-6000:]}")
    assert proc.returncode == 0, log[-6000:]
    return json.loads((out / "stats.json").read_text()), time.perf_counter() - started


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    pytest.importorskip("accelerate")
    torch = pytest.importorskip("torch")
    tmp = tmp_path_factory.mktemp("ddp")
    launch = [sys.executable, "-m", "accelerate.commands.launch", "--multi_gpu",
              "--num_processes", "2", "--num_machines", "1", "--mixed_precision", "no",
              "--dynamo_backend", "no", "--main_process_port", str(_free_port())]  # fmt: skip
    started = time.perf_counter()
    procs = [  # the reference and the two-process run side by side: CI has two cores
        _start([sys.executable, str(SCRIPT), *ARGS], tmp / "one"),
        _start([*launch, str(SCRIPT), *ARGS], tmp / "two"),
    ]
    (one, _), (two, _) = _finish(procs[0], tmp / "one"), _finish(procs[1], tmp / "two")
    print(f"\nboth runs: {time.perf_counter() - started:.1f} s")
    return {
        "stats": (one, two),
        "weights": (torch.load(tmp / "one" / "weights.pt"), torch.load(tmp / "two" / "weights.pt")),
    }


def _adapter(name: str) -> str:
    return name.split(".")[-2]  # ...lora_A.<adapter>.weight


@pytest.mark.local
@pytest.mark.slow
def test_two_gloo_processes_take_the_one_process_step(runs: dict[str, Any]) -> None:
    torch = pytest.importorskip("torch")
    from cosplay_agents.training.optim.adapters import AdapterModel

    one, two = runs["weights"]
    assert one.keys() == two.keys() and len(one) > 0
    init = {n: p.detach() for n, p in AdapterModel.from_pretrained("tiny", seed=0)
            .peft.named_parameters() if "lora_" in n}  # fmt: skip
    worst: dict[str, float] = {}
    moved: dict[str, float] = {}
    for name in one:
        adapter = _adapter(name)
        worst[adapter] = max(worst.get(adapter, 0.0), float((one[name] - two[name]).abs().max()))
        moved[adapter] = max(moved.get(adapter, 0.0), float((one[name] - init[name]).abs().max()))
        if adapter in UNTRAINED:  # never trained: bit for bit the initial weights, both runs
            assert torch.equal(one[name], init[name]) and torch.equal(two[name], init[name])
    print(f"max |one - two| per adapter: {worst}; max |one - initial|: {moved}")
    assert set(worst) == set(TRAINED + UNTRAINED)
    for adapter in TRAINED:
        assert worst[adapter] <= ATOL, (adapter, worst[adapter])
        assert moved[adapter] >= 50 * ATOL, (adapter, moved[adapter])  # the steps did move it


@pytest.mark.local
@pytest.mark.slow
def test_two_process_statistics_and_guard(runs: dict[str, Any]) -> None:
    one, two = runs["stats"]
    assert (one["processes"], two["processes"]) == (1, 2)
    assert len(one["steps"]) == len(two["steps"]) == 3
    for a, b in zip(one["steps"], two["steps"], strict=True):
        for key in ("adapter", "samples", "groups", "zero_spread_groups", "tokens", "version",
                    "optimizer_steps", "reward_mean"):  # fmt: skip
            assert a[key] == b[key], key
        for key in ("loss", "kl", "clip_fraction"):
            assert b[key] == pytest.approx(a[key], rel=1e-4, abs=1e-6), key
        assert "processes" not in a["extra"] and b["extra"]["processes"] == 2.0
    assert one["steps"][0]["samples"] == 16 and one["steps"][2]["samples"] == 16
    assert two["kl"] == pytest.approx(one["kl"], rel=1e-4)
    assert one["guard"] is None
    assert two["guard"].startswith("refused: ranks [1] were given a different batch than rank 0")
