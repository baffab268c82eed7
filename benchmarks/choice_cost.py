"""What a Tetris decision and an SFT example cost the embedded model, before and after issue 29.

With the embedded SmolLM2-135M-Instruct on this machine, in one run:

* **decisions/s, before**: :class:`~cosplay_agents.decision.SkillAgent` deciding by reply with
  constrained choice (its full prompt, every legal placement scored by log-likelihood; float32,
  the backend's default), a handful of decisions from the start of seed 0's game, no bank;
* **decisions/s, after**: the same agent with ``decide="option"`` (its own option prompt,
  :func:`~cosplay_agents.decision.options.option_prompt`: one lettered option per distinct
  effect, each scored at the end of its line in one forward pass, as the trained agent plays)
  over ``--decisions`` moves, for float32 and bfloat16 weights, 1 and 2 torch threads, with
  and without the prefix cache;
* **SFT examples/s, before and after**: option-distribution SFT
  (:func:`~cosplay_agents.training.optim.choice.train_choice_sft`) on the same decisions as
  training builds them (:func:`~cosplay_agents.training.option_recipe.option_examples` of
  teacher-labelled states), LoRA on every layer in float32 (before) against bfloat16 and the
  recipe's top layers only (after).

Each row prints prompt tokens, cached tokens and the rate, and its ratio to the "before" row.
Issue 29's targets: >= 5 decisions/s on two cores, <= 0.5 s an SFT example.

    python benchmarks/choice_cost.py [--decisions 40] [--agent-decisions 3] [--examples 16]
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import torch
from agent_episode import time_episode

import cosplay_envs  # noqa: F401  (registers the envs)
from cosplay_agents.baselines import make_baseline
from cosplay_agents.decision import SkillAgent
from cosplay_agents.llm import LocalBackend
from cosplay_agents.training.optim.adapters import AdapterModel, LoraSettings
from cosplay_agents.training.optim.choice import ChoiceConfig, train_choice_sft
from cosplay_agents.training.option_recipe import (
    OPTION_ADAPTER,
    OPTION_AGENT,
    OptionRecipe,
    option_examples,
)
from cosplay_agents.training.rollout.teacher_values import collect_states

ENV_ID = "cosplay/Tetris-v0"
#: How the option agent decides: as the trained agent does (its readout included).
OPTION_MODE = {key: OPTION_AGENT[key] for key in ("decide", "readout")}
#: Issue 29's targets.
TARGET_DECISIONS_PER_S, TARGET_SECONDS_PER_EXAMPLE = 5.0, 0.5


def time_agent(backend: LocalBackend, decisions: int, threads: int, **options: Any) -> dict:
    """The SkillAgent playing ``decisions`` moves of seed 0's game with ``options``."""
    torch.set_num_threads(threads)
    agent = SkillAgent(backend, "tetris", seed=0, skills="none", **options)
    cached: list[int] = []  # the usage meter has no cached-token count: read it off each choice
    choose = backend.choose_option

    def counting(*args: Any, **kwargs: Any) -> Any:
        choice = choose(*args, **kwargs)
        cached.append(choice.cached_tokens)
        return choice

    backend.choose_option = counting  # type: ignore[method-assign]
    try:
        episode = time_episode(agent, ENV_ID, decisions)
    finally:
        del backend.choose_option  # the class's method again
    return {
        "per_s": episode.per_second,
        "prompt": episode.per_decision("prompt_tokens"),
        "cached": sum(cached) / episode.decisions,
        "n": episode.decisions,
    }


def time_sft(examples: list[Any], dtype: str, top_layers: int, threads: int) -> dict:
    """Seconds per example of one SFT epoch (after one untimed warm-up step)."""
    torch.set_num_threads(threads)
    model = AdapterModel.from_pretrained(
        "smollm2", (OPTION_ADAPTER,), LoraSettings(top_layers=top_layers), dtype=dtype
    )
    config = ChoiceConfig(epochs=1, batch_size=4)
    train_choice_sft(model, OPTION_ADAPTER, examples[:1], config)
    start = time.perf_counter()
    train_choice_sft(model, OPTION_ADAPTER, examples[1:], config)
    seconds = (time.perf_counter() - start) / (len(examples) - 1)
    prompt = sum(len(e.input_ids) for e in examples) / len(examples)
    return {"per_s": 1 / seconds, "seconds": seconds, "prompt": prompt, "cached": 0.0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--decisions", type=int, default=40, help="option-agent decisions a row")
    parser.add_argument("--agent-decisions", type=int, default=3, help="reply-agent decisions")
    parser.add_argument("--examples", type=int, default=16, help="SFT examples a row")
    args = parser.parse_args()
    start = time.perf_counter()
    backends = {dtype: LocalBackend.embedded(dtype=dtype) for dtype in ("float32", "bfloat16")}
    print(f"embedded SmolLM2-135M-Instruct loaded twice in {time.perf_counter() - start:.1f} s")
    rows: list[tuple[str, str, int, str, dict[str, Any]]] = []
    before = time_agent(backends["float32"], args.agent_decisions, 2, constrained=True)
    rows.append((f"reply agent ({before['n']} dec)", "float32", 2, "-", before))
    for dtype, backend in backends.items():
        for threads in (1, 2):
            for prefix in (False, True):
                backend.prefix_slots = 2 if prefix else 0
                backend.clear_prefix_cache()
                row = time_agent(backend, args.decisions, threads, **OPTION_MODE)
                rows.append(("option agent", dtype, threads, "yes" if prefix else "no", row))
    print(f"{'decisions':<22}{'dtype':<10}{'threads':>7}{'prefix':>8}{'prompt tok':>12}"
          f"{'cached tok':>12}{'dec/s':>9}{'x before':>10}")  # fmt: skip
    for path, dtype, threads, prefix, row in rows:
        ratio = row["per_s"] / before["per_s"]
        print(f"{path:<22}{dtype:<10}{threads:>7}{prefix:>8}{row['prompt']:>12.0f}"
              f"{row['cached']:>12.0f}{row['per_s']:>9.2f}{ratio:>9.1f}x")  # fmt: skip
    best = max(r[4]["per_s"] for r in rows if r[2] == 2)
    met = "met" if best >= TARGET_DECISIONS_PER_S else "missed"
    print(
        f"best on two threads: {best:.2f} decisions/s (target >= {TARGET_DECISIONS_PER_S}: {met})"
    )
    for backend in backends.values():
        backend.close()

    recipe = OptionRecipe(train_seeds=(300_000, 300_001), max_steps=args.examples)
    states = collect_states(
        "tetris",
        {"scripted": make_baseline("scripted", "tetris", seed=0)},
        seeds=recipe.train_seeds,
        max_steps=args.examples,
    )
    tokenizer = LocalBackend.embedded().tokenizer
    examples = option_examples(states, tokenizer, temperature=1.0, seed=0)[: args.examples + 1]
    sft_rows = [
        ("every layer (before)", "float32", 0),
        ("every layer", "bfloat16", 0),
        (f"top {recipe.lora.top_layers} layers (after)", "bfloat16", recipe.lora.top_layers),
    ]
    print(f"\n{'SFT':<26}{'dtype':<10}{'prompt tok':>12}{'s/example':>11}{'x before':>10}")
    first = None
    for name, dtype, top in sft_rows:
        row = time_sft(examples, dtype, top, threads=2)
        first = first or row
        print(f"{name:<26}{dtype:<10}{row['prompt']:>12.0f}{row['seconds']:>11.3f}"
              f"{first['seconds'] / row['seconds']:>9.1f}x")  # fmt: skip
    met = "met" if row["seconds"] <= TARGET_SECONDS_PER_EXAMPLE else "missed"
    print(
        f"after: {row['seconds']:.3f} s an example (target <= {TARGET_SECONDS_PER_EXAMPLE}: {met})"
    )


if __name__ == "__main__":
    main()
