"""Peak memory of cold-start SFT: examples per forward/backward pass, checkpointing or not.

One SFT epoch of ``--examples`` teacher replies (~``--prompt-tokens``-token prompts, the
decision agent's size on 2048 and Candy) trains ``action_taking`` of the embedded
SmolLM2-135M at ``--batch`` examples per optimiser step, in a fresh process per
configuration, so each peak RSS (the child's own ``ru_maxrss``) is the loaded model plus that
training and nothing else:

* ``minibatch=BATCH``: the whole batch in one pass (what SFT did before ``minibatch``);
* ``minibatch=1``: one example per pass, gradients accumulated (the default);
* ``minibatch=1 + checkpointing``: also ``activation_checkpointing=True``.

The update is the same in all three (``tests/training/test_sft.py`` checks it); only the
peak memory and the time differ. The ratio printed last is the old peak over the default's.

    python benchmarks/sft_memory.py                # SmolLM2-135M, 8 examples, batch 4
    python benchmarks/sft_memory.py --model tiny   # the tiny test model (seconds)
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from fresh_process import benchmark_parser, peak_rss_mb, print_child_row, run_row

LINE = "Board (rows top to bottom, 0 = empty): 2 4 8 16 | 0 2 4 8 | 0 0 2 4 | 0 0 0 2. "


def run_child(args: argparse.Namespace) -> dict[str, Any]:
    """Load the model, train one epoch with ``args``' settings; report time and memory."""
    import torch

    from cosplay_agents.training.optim.adapters import AdapterModel
    from cosplay_agents.training.optim.sft import SFTConfig, SFTExample, train_sft

    torch.set_num_threads(args.threads)
    am = AdapterModel.from_pretrained(args.model)
    loaded = peak_rss_mb()
    tokens = len(am.tokenizer(LINE)["input_ids"])
    prompt = LINE * max(1, args.prompt_tokens // tokens)
    examples = [
        SFTExample("action_taking", f"{prompt}Move {i}.", "INTENTION: keep the corner.\nACTION: 1")
        for i in range(args.examples)
    ]
    config = SFTConfig(
        epochs=1,
        batch_size=args.batch,
        minibatch=args.minibatch,
        activation_checkpointing=args.checkpointing,
        max_length=args.prompt_tokens * 2,
    )
    started = time.perf_counter()
    history = train_sft(am, examples, config)
    return {
        "seconds": time.perf_counter() - started,
        "loaded_mb": loaded,
        "loss": history["action_taking"][0],
        "prompt_tokens": len(am.tokenizer(examples[0].prompt)["input_ids"]),
    }


def _child(args: argparse.Namespace, minibatch: int, checkpointing: bool) -> dict[str, Any]:
    flags = ["--model", args.model, "--examples", str(args.examples), "--batch", str(args.batch),
             "--prompt-tokens", str(args.prompt_tokens), "--threads", str(args.threads),
             "--minibatch", str(minibatch)]  # fmt: skip
    return run_row(__file__, flags + (["--checkpointing"] if checkpointing else []))


def main() -> None:
    p = benchmark_parser(__doc__.split("\n")[0])
    p.add_argument("--batch", type=int, default=4, help="examples per optimiser step")
    p.add_argument("--prompt-tokens", type=int, default=740)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--minibatch", type=int, default=1, help=argparse.SUPPRESS)
    p.add_argument("--checkpointing", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        print_child_row(lambda: run_child(args))
        return
    configs = {
        f"minibatch={args.batch} (old)": (args.batch, False),
        "minibatch=1 (default)": (1, False),
        "minibatch=1 + checkpointing": (1, True),
    }
    rows = {name: _child(args, mb, ckpt) for name, (mb, ckpt) in configs.items()}
    print(f"model={args.model} examples={args.examples} batch={args.batch} threads={args.threads}")
    print(f"{'configuration':30} {'prompt':>6} {'seconds':>8} {'loss':>7} {'peak RSS MB':>12}")
    for name, r in rows.items():
        if "failed" in r:
            print(f"{name:30} {r['failed']}")
            continue
        print(
            f"{name:30} {r['prompt_tokens']:6d} {r['seconds']:8.1f} {r['loss']:7.4f} "
            f"{r['peak_rss_mb']:12.0f}"
        )
    old, new = rows[f"minibatch={args.batch} (old)"], rows["minibatch=1 (default)"]
    if "failed" not in old and "failed" not in new:
        print(f"peak RSS old/default: {old['peak_rss_mb'] / new['peak_rss_mb']:.2f}x")


if __name__ == "__main__":
    main()
