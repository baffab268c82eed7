"""GRPO updates under ``accelerate launch``: one global batch per step, DDP across processes.

Builds the base (``--model tiny`` or a local HF folder) with the five LoRA adapters, and for
each adapter named in ``--steps`` (in order) samples ``--prompts`` prompts x ``--group``
completions on rank 0 (fixed seeds), scores them with a reward that varies within groups,
broadcasts the batch, and runs one ``GRPOTrainer.step`` on every process. Rank 0 then writes
every adapter's LoRA weights (``weights.pt``) and the step statistics and timings
(``stats.json``) to ``--out``; before that every rank checks that all replicas hold the same
weights. The same script with no launcher is the one-process reference, so a run on N
processes can be compared with it weight for weight.

    python benchmarks/grpo_distributed.py --out one                       # one process
    ACCELERATE_USE_CPU=1 accelerate launch --multi_gpu --num_processes 2 \\
        benchmarks/grpo_distributed.py --out two                          # 2 CPU processes
    accelerate launch --multi_gpu --num_processes 8 benchmarks/grpo_distributed.py \\
        --model PATH --minibatch 8 --out gpu8                             # 8 GPUs, DDP
    python benchmarks/grpo_distributed.py --model PATH --minibatch 8 --device cuda --out gpu1

(``accelerate launch --cpu --num_processes 2`` starts a single process unless it is given an
MPI hostfile; ``--multi_gpu`` is accelerate's torchrun launcher, and ``ACCELERATE_USE_CPU``
puts its processes on the CPU over gloo.)

``--single-last`` gives the last step one sample with an advantage (the others none), so on
two or more processes some rank has an empty shard and must still join the all-reduce.
``--check-guard`` then hands the ranks batches that differ (rank-dependent rewards) and
records whether the trainer refused them on every rank (it must, without hanging).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import time
from pathlib import Path

PROMPTS = [
    "Legal actions: 0. up 1. down 2. left 3. right",
    "Score: 128 Board: 2 4 8 16",
    "Lines cleared: 3. Legal actions: 0. left 1. right",
    "Moves left: 12. Legal actions: 0. swap a1 a2",
    "SKILL: 1 SKILL: 2 yes no approve veto defer",
]


def _reward(ids: list[int]) -> float:
    return sum(i % 2 == 0 for i in ids) / max(len(ids), 1)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", default="tiny", help="'tiny' or a local Hugging Face folder")
    p.add_argument("--steps", default="action_taking,skill_retrieval,action_taking",
                   help="comma-separated adapters, one GRPO step each, in order")  # fmt: skip
    p.add_argument("--prompts", type=int, default=4)
    p.add_argument("--group", type=int, default=4, help="completions per prompt (G)")
    p.add_argument("--tokens", type=int, default=12, help="max new tokens per completion")
    p.add_argument("--epochs", type=int, default=2)
    p.add_argument("--lr", type=float, default=5e-4)
    p.add_argument("--minibatch", type=int, default=1)
    p.add_argument("--dropout", type=float, default=0.0, help="LoRA dropout")
    p.add_argument("--dtype", default="float32")
    p.add_argument("--device", default="cpu", help="one process only; else accelerate's")
    p.add_argument("--threads", type=int, default=1, help="torch threads per process")
    p.add_argument("--single-last", action="store_true")
    p.add_argument("--check-guard", action="store_true")
    p.add_argument("--out", type=Path, required=True, help="folder for weights.pt, stats.json")
    return p


def main(argv: list[str] | None = None) -> None:
    args = _parser().parse_args(argv)
    import torch

    from cosplay_agents.core.seeding import derive_seed
    from cosplay_agents.training.optim.adapters import AdapterModel, LoraSettings
    from cosplay_agents.training.optim.distributed import DataParallel
    from cosplay_agents.training.optim.grpo import GRPOTrainer
    from cosplay_agents.training.optim.grpo_config import GRPOConfig

    torch.set_num_threads(args.threads)
    par = DataParallel.from_environment()
    device = str(par.device) if par is not None else args.device
    am = AdapterModel.from_pretrained(
        args.model, settings=LoraSettings(dropout=args.dropout), dtype=args.dtype,
        device=device, seed=0,
    )  # fmt: skip
    cfg = GRPOConfig(lr=args.lr, epochs=args.epochs, group_size=args.group,
                     max_new_tokens=args.tokens, minibatch=args.minibatch)  # fmt: skip
    trainer = GRPOTrainer(am, cfg, seed=0, parallel=par)
    main_rank = par is None or par.is_main
    steps, samples = [], []
    adapters = args.steps.split(",")
    for k, adapter in enumerate(adapters):
        samples = []
        if main_rank:  # rank 0 samples; the others receive its batch
            for p in range(args.prompts):
                prompt = am.tokenizer.encode(PROMPTS[p % len(PROMPTS)])
                seed = derive_seed("grpo_distributed", k, p)
                drawn = trainer.sample(adapter, prompt, group=f"{k}/{p}", seed=seed)
                for s in drawn:
                    s.reward = _reward(s.completion_ids)
                samples += drawn
        if par is not None:
            samples = par.broadcast(samples)
        adv = None
        if args.single_last and k == len(adapters) - 1:
            adv = [1.0] + [None] * (len(samples) - 1)
        if par is not None:
            par.barrier()  # time the update, not rank 0's sampling
        started = time.perf_counter()
        stats = trainer.step(samples, advantages=adv)
        wall = time.perf_counter() - started
        steps.append(stats.as_dict() | {"seconds": wall})
    kl = trainer.kl(samples)
    weights = {n: p.detach().cpu().clone() for n, p in am.peft.named_parameters() if "lora_" in n}
    digest = hashlib.blake2b(digest_size=16)
    for name in sorted(weights):
        digest.update(
            name.encode() + weights[name].contiguous().view(torch.uint8).numpy().tobytes()
        )
    guard = None
    if par is not None:
        par.agree("adapter weights after the run", digest.hexdigest())  # raises if they differ
        if args.check_guard:
            bad = [dataclasses.replace(s, reward=s.reward + par.rank) for s in samples]
            try:
                trainer.step(bad, allow_stale=True)
                guard = "not refused"
            except RuntimeError as exc:
                guard = f"refused: {exc}"
    if main_rank:
        args.out.mkdir(parents=True, exist_ok=True)
        torch.save(weights, args.out / "weights.pt")
        report = {
            "processes": 1 if par is None else par.world,
            "device": device,
            "steps": steps,
            "kl": kl,
            "weights_digest": digest.hexdigest(),
            "guard": guard,
        }
        (args.out / "stats.json").write_text(json.dumps(report, indent=1, sort_keys=True))
        for s in steps:
            print(f"{s['adapter']:>16}  samples {s['samples']:3d}  tokens {s['tokens']:4d}  "
                  f"loss {s['loss']:+.6f}  update {s['seconds']:.2f} s")  # fmt: skip
    if par is not None:
        par.barrier()


if __name__ == "__main__":
    main()
