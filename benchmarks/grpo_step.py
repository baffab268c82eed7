"""One GRPO update step: cosplay's trainer against TRL's GRPOTrainer, same model and shapes.

Both sides start from the same base (``--model tiny`` or a local HF folder) with the same
five LoRA adapters, train ``action_taking`` on ``--prompts`` prompts x ``--group`` completions
of up to ``--tokens`` new tokens, one epoch, the same lr / KL / clip, and a reward that varies
within groups. A step = sampling the completions + the update, as each library does it. Each
side runs in its own subprocess so peak memory (max RSS) is its own. Prints one table with
the ratios (TRL / cosplay).

    python benchmarks/grpo_step.py                  # tiny model, CPU
    python benchmarks/grpo_step.py --model PATH     # e.g. the SmolLM2-135M folder
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time

PROMPTS = [
    "Legal actions: 0. up 1. down 2. left 3. right",
    "Score: 128 Board: 2 4 8 16",
    "Lines cleared: 3. Legal actions: 0. left 1. right",
    "Moves left: 12. Legal actions: 0. swap a1 a2",
]


def _reward(ids: list[int]) -> float:
    return sum(i % 2 == 0 for i in ids) / max(len(ids), 1)


def _setup(args: argparse.Namespace):  # noqa: ANN202
    import torch

    from cosplay_agents.training.optim.adapters import AdapterModel, LoraSettings
    from cosplay_agents.training.optim.models import load_base

    torch.set_num_threads(args.threads)
    model, tok = load_base(args.model)
    am = AdapterModel(model, tok, settings=LoraSettings(r=16, alpha=32, dropout=0.0))
    am.activate("action_taking")
    return am, tok, (PROMPTS * 8)[: args.prompts]


def run_ours(args: argparse.Namespace) -> dict:
    from cosplay_agents.training.optim.grpo import GRPOTrainer
    from cosplay_agents.training.optim.grpo_config import GRPOConfig

    am, tok, prompts = _setup(args)
    cfg = GRPOConfig(
        lr=1e-4,
        kl_coef=0.05,
        clip=0.2,
        epochs=1,
        temperature=1.0,
        max_new_tokens=args.tokens,
        group_size=args.group,
    )
    trainer = GRPOTrainer(am, cfg, seed=0)
    start = time.perf_counter()
    samples = []
    for j, p in enumerate(prompts):
        for s in trainer.sample("action_taking", tok(p).input_ids, group=str(j)):
            s.reward = _reward(s.completion_ids)
            samples.append(s)
    stats = trainer.step(samples)
    seconds = time.perf_counter() - start
    tokens = sum(len(s.completion_ids) for s in samples)
    return {"seconds": seconds, "tokens": tokens, "loss": stats.loss}


def run_trl(args: argparse.Namespace) -> dict:
    import torch
    from datasets import Dataset
    from peft import get_peft_model
    from trl import GRPOConfig, GRPOTrainer

    from cosplay_agents.training.optim.adapters import LoraSettings
    from cosplay_agents.training.optim.models import load_base

    # TRL wants a PEFT model whose adapter is "default" when beta > 0 (it copies it as the
    # reference); a fresh LoRA equals the base, so the KL reference is the same as ours.
    torch.set_num_threads(args.threads)
    model, tok = load_base(args.model)
    pm = get_peft_model(model, LoraSettings(r=16, alpha=32, dropout=0.0).peft_config())
    prompts = (PROMPTS * 8)[: args.prompts]
    counted = {"tokens": 0}

    def reward(completions, completion_ids=None, **_):  # noqa: ANN001, ANN202
        ids = completion_ids or [tok(c).input_ids for c in completions]
        counted["tokens"] += sum(len(i) for i in ids)
        return [_reward(i) for i in ids]

    with tempfile.TemporaryDirectory() as out:
        cfg = GRPOConfig(
            output_dir=out,
            per_device_train_batch_size=args.prompts * args.group,
            num_generations=args.group,
            max_completion_length=args.tokens,
            max_steps=1,
            learning_rate=1e-4,
            beta=0.05,
            epsilon=0.2,
            num_iterations=1,
            temperature=1.0,
            report_to="none",
            use_cpu=True,
            bf16=False,
            save_strategy="no",
            logging_steps=1,
            disable_tqdm=True,
        )
        trainer = GRPOTrainer(
            model=pm,
            reward_funcs=reward,
            args=cfg,
            train_dataset=Dataset.from_dict({"prompt": prompts}),
            processing_class=tok,
        )
        start = time.perf_counter()
        trainer.train()
        seconds = time.perf_counter() - start
    return {"seconds": seconds, "tokens": counted["tokens"], "loss": None}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default="tiny")
    p.add_argument("--prompts", type=int, default=4)
    p.add_argument("--group", type=int, default=4)
    p.add_argument("--tokens", type=int, default=32)
    # One thread by default: on a 2-core machine with anything else running, two torch threads
    # spin-wait on each other around the many small ops of a tiny model's decode loop and the
    # step becomes 10-16x slower for either library (measured), which measures the machine.
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--impl", choices=("ours", "trl"), help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.impl:
        out = (run_ours if args.impl == "ours" else run_trl)(args)
        out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(json.dumps(out))
        return
    rows = {}
    for impl in ("ours", "trl"):
        cmd = [sys.executable, __file__, "--impl", impl] + sys.argv[1:]
        done = subprocess.run(cmd, capture_output=True, text=True, check=True)
        rows[impl] = json.loads(done.stdout.strip().splitlines()[-1])
    print(f"model={args.model} prompts={args.prompts} group={args.group} tokens<={args.tokens}")
    print(f"{'impl':8} {'seconds':>8} {'tokens':>7} {'tok/s':>8} {'peak RSS MB':>12}")
    for impl, r in rows.items():
        rate = r["tokens"] / r["seconds"]
        print(f"{impl:8} {r['seconds']:8.2f} {r['tokens']:7d} {rate:8.1f} {r['peak_rss_mb']:12.0f}")
    ours, trl = rows["ours"], rows["trl"]
    speed = (ours["tokens"] / ours["seconds"]) / (trl["tokens"] / trl["seconds"])
    print(
        f"cosplay/TRL tokens per second: {speed:.2f}x; "
        f"peak RSS cosplay/TRL: {ours['peak_rss_mb'] / trl['peak_rss_mb']:.2f}x"
    )


if __name__ == "__main__":
    main()
