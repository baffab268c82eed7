"""Peak memory of one GRPO update: completion-only minibatched log-probs vs the full vocabulary.

The update (``trainer.step(samples)``) of the embedded SmolLM2-135M trains ``action_taking``
on ``--samples`` completions of ~``--prompt-tokens``-token prompts (``--group`` per prompt,
up to ``--tokens`` new tokens each). Sampling is done once, in its own process, and reported
separately; every configuration then loads the same samples in a fresh process, so each peak
RSS (the child's own ``ru_maxrss``) is the model plus that update and nothing else.

* ``new``: the trainer as it is (log-probs at completion positions only, ``--minibatch``
  samples per forward/backward with gradient accumulation).
* ``old``: the same step with the log-probs taken the previous way: the model's full forward,
  a ``[batch, sequence, vocab]`` float ``log_softmax`` over every position, the whole batch in
  one pass. It is measured at ``--old-samples`` (4) only: at 32 samples of this length it was
  killed by the kernel at 22.7 GB, so it is never run there.

One epoch per update: every epoch runs the same minibatches, so the peak does not depend on
the number of epochs (only the time does).

    python benchmarks/grpo_memory.py                  # SmolLM2-135M, 32 samples
    python benchmarks/grpo_memory.py --model tiny     # the tiny test model (seconds)
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BODY = (
    "You are playing 2048 on a 4x4 board. Tiles with the same number merge into one when "
    "they collide; each merge adds the new tile's value to the score. After every move a 2 "
    "or a 4 appears in an empty cell. The game ends when no move changes the board. "
    "Board (rows top to bottom, 0 = empty): 2 4 8 16 | 0 2 4 8 | 0 0 2 4 | 0 0 0 2. "
    "Score: 1284. Highest tile: 128. Empty cells: 6. Moves so far: 96. "
    "Skill in use: corner-anchor (keep the largest tile in the bottom-left corner; prefer "
    "left and down; use right only when left and down are both blocked; never up). "
    "Previous moves: left, down, left, left, down, right, down, left. "
    "Legal actions: 0. up 1. down 2. left 3. right. "
    "Reply with one line 'REASONING: ...' and one line 'ACTION: <number>'. "
)


def _rss_now_mb() -> float:
    """Resident set size now (Linux ``/proc``), for the memory already held before the step."""
    pages = int(Path("/proc/self/statm").read_text().split()[1])
    return pages * resource.getpagesize() / 2**20


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _trainer(args: argparse.Namespace, minibatch: int | None):  # noqa: ANN202
    import torch

    from cosplay_agents.training.optim.adapters import AdapterModel
    from cosplay_agents.training.optim.grpo import GRPOTrainer
    from cosplay_agents.training.optim.grpo_config import GRPOConfig

    torch.set_num_threads(args.threads)
    am = AdapterModel.from_pretrained(args.model)  # the five adapters, default LoRA settings
    cfg = GRPOConfig(
        epochs=1, max_new_tokens=args.tokens, group_size=args.group, minibatch=minibatch
    )
    return am, GRPOTrainer(am, cfg, seed=0)


def _prompts(tok, n: int, length: int) -> list[list[int]]:  # noqa: ANN001
    """``n`` chat prompts of about ``length`` tokens (lengths spread by a few tokens)."""
    head = tok("<|im_start|>user\n").input_ids
    tail = tok("<|im_end|>\n<|im_start|>assistant\n").input_ids
    out = []
    for j in range(n):
        target = length + 4 * j - 2 * (n - 1)
        body = tok(f"Game {j}. " + BODY * (2 + length // 100)).input_ids
        out.append(head + body[: target - len(head) - len(tail)] + tail)
    return out


def run_sample(args: argparse.Namespace) -> dict:
    """Draw the samples every configuration trains on; write them to ``args.samples_file``."""
    am, trainer = _trainer(args, None)
    start = time.perf_counter()
    rows: list[dict] = []
    prompts = _prompts(am.tokenizer, -(-args.samples // args.group), args.prompt_tokens)
    for j, prompt in enumerate(prompts):
        for k, s in enumerate(trainer.sample("action_taking", prompt, group=f"g{j}")):
            s.reward = float((k + j) % 3)  # spread within every group: no group is dropped
            rows.append(s.__dict__)
    Path(args.samples_file).write_text(json.dumps(rows[: args.samples]))
    return {
        "seconds": time.perf_counter() - start,
        "prompt_tokens": sum(len(r["prompt_ids"]) for r in rows) / len(rows),
        "completion_tokens": sum(len(r["completion_ids"]) for r in rows) / len(rows),
    }


def _full_vocab_logprobs(self, ids, attn, mask=None):  # noqa: ANN001, ANN202
    """The previous ``GRPOTrainer._logprobs``: full logits and log_softmax at every position."""
    import torch

    logits = self.model.peft(input_ids=ids, attention_mask=attn).logits[:, :-1].float()
    logp = torch.log_softmax(logits / self.config.temperature, dim=-1)
    return logp.gather(2, ids[:, 1:].unsqueeze(2)).squeeze(2)


def _vm_size() -> int:
    """Virtual size of this process now, in bytes (Linux ``/proc``)."""
    pages = int(Path("/proc/self/statm").read_text().split()[0])
    return pages * resource.getpagesize()


def run_step(args: argparse.Namespace) -> dict:
    """One ``trainer.step`` on the first ``args.samples`` stored samples.

    The step may grow the address space by at most ``--budget-gb``: past it an allocation
    fails inside this process (reported as a failed row) instead of the kernel's OOM killer
    picking a victim on a shared machine.
    """
    import types

    from cosplay_agents.training.optim.grpo import Sample

    am, trainer = _trainer(args, None if args.minibatch == 0 else args.minibatch)
    if args.impl == "old":
        trainer._logprobs = types.MethodType(_full_vocab_logprobs, trainer)
    rows = json.loads(Path(args.samples_file).read_text())[: args.samples]
    samples = [Sample(**r) for r in rows]
    before, setup_peak = _rss_now_mb(), _peak_mb()
    limit = _vm_size() + int(args.budget_gb * 2**30)
    resource.setrlimit(resource.RLIMIT_AS, (limit, resource.getrlimit(resource.RLIMIT_AS)[1]))
    start = time.perf_counter()
    try:
        stats = trainer.step(samples)
    except (RuntimeError, MemoryError) as exc:
        return {"failed": f"over --budget-gb {args.budget_gb}: {str(exc)[:80]}"}
    return {
        "seconds": time.perf_counter() - start,
        "tokens": stats.tokens,
        "loss": stats.loss,
        "rss_before_mb": before,
        "setup_peak_mb": setup_peak,
    }


def _child(args: argparse.Namespace, *extra: str) -> dict:
    cmd = [sys.executable, __file__, *extra, "--samples-file", args.samples_file]
    for flag in ("model", "group", "tokens", "prompt_tokens", "threads", "budget_gb"):
        cmd += [f"--{flag.replace('_', '-')}", str(getattr(args, flag))]
    done = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    from cosplay_agents.training.optim.grpo_config import GRPOConfig

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default="smollm2", help="'smollm2' (embedded), 'tiny' or a folder")
    p.add_argument("--samples", type=int, default=32, help="samples in the measured step")
    p.add_argument("--old-samples", type=int, default=4, help="batch of the old-vs-new rows")
    p.add_argument(
        "--minibatch",
        type=int,
        default=GRPOConfig().minibatch,
        help="samples per forward/backward of the new path (0: the whole batch)",
    )
    p.add_argument("--group", type=int, default=4, help="completions per prompt")
    p.add_argument("--tokens", type=int, default=20, help="max new tokens per completion")
    p.add_argument("--prompt-tokens", type=int, default=470)
    p.add_argument("--budget-gb", type=float, default=12.0, help="most a step may add (guard)")
    # One thread by default, as in grpo_step.py: the machine is shared, and memory, the thing
    # measured, does not depend on it.
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--phase", choices=("sample", "step"), help=argparse.SUPPRESS)
    p.add_argument("--impl", choices=("new", "old"), default="new", help=argparse.SUPPRESS)
    p.add_argument("--samples-file", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.phase:
        out = (run_sample if args.phase == "sample" else run_step)(args)
        out["peak_rss_mb"] = _peak_mb()
        print(json.dumps(out))
        return
    if args.old_samples > 8:
        p.error("--old-samples above 8 risks the machine (32 samples took 22.7 GB)")
    big, small, mb = str(args.samples), str(args.old_samples), str(args.minibatch)
    configs = {  # name -> (impl, samples, minibatch); 0 = the whole batch in one pass
        f"new n={big} mb={mb}": ("new", big, mb),
        f"new n={small} mb={mb}": ("new", small, mb),
        f"new n={small} mb=all": ("new", small, "0"),
        f"old n={small} full-vocab": ("old", small, "0"),
    }
    with tempfile.TemporaryDirectory() as tmp:
        args.samples_file = str(Path(tmp) / "samples.json")
        drawn = _child(args, "--phase", "sample", "--samples", big)
        rows = {
            name: _child(args, "--phase", "step", "--impl", impl, "--samples", n, "--minibatch", m)
            for name, (impl, n, m) in configs.items()
        }
    print(
        f"model={args.model} threads={args.threads} prompt~{drawn['prompt_tokens']:.0f} "
        f"completion~{drawn['completion_tokens']:.1f} tokens; sampling (own process): "
        f"{drawn['seconds']:.0f} s, peak RSS {drawn['peak_rss_mb']:.0f} MB"
    )
    print(f"{'step':26} {'tokens':>6} {'seconds':>8} {'RSS before MB':>14} {'peak RSS MB':>12}")
    for name, r in rows.items():
        if "failed" in r:
            print(f"{name:26} {r['failed']}")
            continue
        print(
            f"{name:26} {r['tokens']:6d} {r['seconds']:8.1f} "
            f"{r['rss_before_mb']:14.0f} {r['peak_rss_mb']:12.0f}"
        )
    old, new = rows[f"old n={small} full-vocab"], rows[f"new n={small} mb={mb}"]
    if "failed" not in old:
        over = (old["peak_rss_mb"] - old["rss_before_mb"]) / max(
            new["peak_rss_mb"] - new["rss_before_mb"], 1.0
        )
        print(
            f"peak RSS old/new at {small} samples: {old['peak_rss_mb'] / new['peak_rss_mb']:.2f}x"
            f" ({over:.1f}x counting only what the step adds to the loaded model)"
        )


if __name__ == "__main__":
    main()
