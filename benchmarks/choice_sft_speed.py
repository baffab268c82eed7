"""Examples per second of option-distribution SFT, by dtype and CPU threads, with peak memory.

One epoch of :func:`~cosplay_agents.training.optim.choice.train_choice_sft` over
``--examples`` decisions (chat prompts of ~``--prompt-tokens`` tokens ending in a list of
lettered options, one a line, one-hot targets, batch 4) trains ``action_taking`` of the
embedded SmolLM2-135M, reading the options as ``--readout`` says (the letter after the list,
or the end of each option's line: :mod:`cosplay_agents.llm.options`). Each configuration
(float32 and bfloat16, where the CPU has bfloat16 instructions, times each thread count) runs
in a fresh process, so its peak RSS (the child's own ``ru_maxrss``) is the loaded model plus
that training and nothing else; one warm-up step is left out of the timing. Issue 29's target
is at most 0.5 s per example.

    python benchmarks/choice_sft_speed.py                # SmolLM2-135M, ~1 minute
    python benchmarks/choice_sft_speed.py --model tiny   # the tiny test model (float32 only)
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from fresh_process import benchmark_parser, peak_rss_mb, print_child_row, run_row

#: Issue 29's target: seconds of SFT per decision example.
TARGET_SECONDS_PER_EXAMPLE = 0.5

LINE = "Board: row 1 . . X X . . . . . . | row 2 . X X X X . X X . . | holes 2, height 7. "
OPTIONS = "ABCDEFGH"


def cpu_has_bfloat16() -> bool:
    """Whether this CPU has native bfloat16 arithmetic (AVX-512 BF16 or AMX); Linux only.

    Without it torch emulates bfloat16 on a CPU, which is slower than float32 and would
    make the comparison say nothing about bfloat16 itself.
    """
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return "avx512_bf16" in flags or "amx_bf16" in flags


def run_child(args: argparse.Namespace) -> dict[str, Any]:
    """Load the model in ``args.dtype``, train one epoch; report time, loss and memory."""
    import torch

    from cosplay_agents.llm.options import read_options
    from cosplay_agents.training.optim.adapters import AdapterModel, LoraSettings
    from cosplay_agents.training.optim.choice import ChoiceConfig, ChoiceExample, train_choice_sft

    torch.set_num_threads(args.threads)
    am = AdapterModel.from_pretrained(
        args.model, settings=LoraSettings(top_layers=args.top_layers), dtype=args.dtype
    )
    loaded = peak_rss_mb()
    tok = am.tokenizer
    listing = "\n".join(f"{letter}: drop at column {i}." for i, letter in enumerate(OPTIONS))

    def example(turn: int, lines: int) -> ChoiceExample:
        messages = [
            {"role": "system", "content": "You play Tetris. Answer with one option letter."},
            {"role": "user", "content": f"Turn {turn}. {LINE * lines}Options:\n{listing}"},
        ]
        reading = read_options(tok, messages, len(OPTIONS), args.readout)
        target = [float(k == turn % len(OPTIONS)) for k in range(len(OPTIONS))]
        return ChoiceExample.from_reading(reading, target)

    bare, per_line = (
        len(example(0, 0).input_ids),
        len(tok(LINE, add_special_tokens=False).input_ids),
    )
    lines = max(0, round((args.prompt_tokens - bare) / per_line))
    examples = [example(i, lines) for i in range(args.examples + 1)]  # the first: warm-up
    config = ChoiceConfig(epochs=1, batch_size=4)
    train_choice_sft(am, "action_taking", examples[:1], config)
    started = time.perf_counter()
    losses = train_choice_sft(am, "action_taking", examples[1:], config)
    seconds = time.perf_counter() - started
    return {
        "seconds": seconds,
        "examples": args.examples,
        "loaded_mb": loaded,
        "loss": losses[0],
        "prompt_tokens": len(examples[1].input_ids),
    }


def _child(args: argparse.Namespace, dtype: str, threads: int) -> dict[str, Any]:
    return run_row(__file__, ["--model", args.model, "--examples", str(args.examples),
                              "--prompt-tokens", str(args.prompt_tokens),
                              "--top-layers", str(args.top_layers), "--readout", args.readout,
                              "--dtype", dtype, "--threads", str(threads)])  # fmt: skip


def main() -> None:
    p = benchmark_parser(__doc__.split("\n")[0], "timed examples per configuration")
    p.add_argument("--prompt-tokens", type=int, default=120)
    p.add_argument("--dtypes", default="float32,bfloat16", help="comma-separated torch dtypes")
    p.add_argument("--threads", default="1,2", help="comma-separated CPU thread counts")
    p.add_argument(
        "--top-layers", type=int, default=0, help="LoRA in the last N layers only (0: all)"
    )
    p.add_argument("--readout", default="line", choices=["letter", "line"])
    p.add_argument("--dtype", default="float32", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        args.threads = int(args.threads)
        print_child_row(lambda: run_child(args))
        return
    dtypes = [d for d in args.dtypes.split(",") if d]
    if "bfloat16" in dtypes and not cpu_has_bfloat16():
        dtypes.remove("bfloat16")
        print("bfloat16 left out: this CPU has no native bfloat16 (torch would emulate it)")
    threads = [int(t) for t in args.threads.split(",") if t]
    print(
        f"model={args.model} examples={args.examples} prompt~{args.prompt_tokens} tokens "
        f"top_layers={args.top_layers or 'all'} readout={args.readout}"
    )
    print(
        f"{'dtype':9} {'threads':>7} {'prompt':>6} {'examples/s':>10} {'s/example':>9} "
        f"{'loss':>7} {'peak RSS MB':>12}  target <= {TARGET_SECONDS_PER_EXAMPLE} s"
    )
    for dtype in dtypes:
        for n in threads:
            r = _child(args, dtype, n)
            if "failed" in r:
                print(f"{dtype:9} {n:7d} {r['failed']}")
                continue
            per = r["seconds"] / r["examples"]
            met = "met" if per <= TARGET_SECONDS_PER_EXAMPLE else "missed"
            print(
                f"{dtype:9} {n:7d} {r['prompt_tokens']:6d} {1 / per:10.2f} {per:9.3f} "
                f"{r['loss']:7.3f} {r['peak_rss_mb']:12.0f}  {met}"
            )


if __name__ == "__main__":
    main()
