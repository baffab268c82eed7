"""LLM decision speed with the embedded model: free generation against constrained choice.

Plays cosplay/2048-v0 for a few steps and asks the embedded SmolLM2-135M-Instruct for each
move twice on the same prompt: (a) free generation (greedy, up to ``--max-tokens`` tokens),
parsed with ``match_choice``; (b) constrained choice among the legal move names, scored by
log-likelihood. Prints decisions per second, prompt tokens per decision, and how often a free
reply named a legal move, in one run, with the ratio constrained / free.

    python benchmarks/llm_decisions.py [--decisions 12] [--max-tokens 16] [--threads 2]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym

import cosplay_envs  # noqa: F401  (registers the envs)
from cosplay_agents.llm import LocalBackend, match_choice

SYSTEM = "You play 2048. Reply with one move name only: up, down, left or right."


def prompts(count: int, seed: int) -> list[tuple[list[dict[str, str]], list[str]]]:
    """``count`` decision prompts from one real game (moves cycle so the board changes)."""
    env = gym.make("cosplay/2048-v0")
    obs, info = env.reset(seed=seed)
    out = []
    for step in range(count):
        legal = list(info["valid_actions"])
        user = f"{obs['text']}\nWhich move? Answer with one of: {', '.join(legal)}."
        out.append(([{"role": "system", "content": SYSTEM}, {"role": "user", "content": user}],
                    legal))  # fmt: skip
        obs, _, terminated, truncated, info = env.step(step % 4)
        if terminated or truncated:
            obs, info = env.reset(seed=seed + step + 1)
    return out


def run(backend: LocalBackend, cases: list, constrained: bool, max_tokens: int) -> dict:
    """Time one pass over ``cases``; return rate, tokens and parse statistics."""
    backend.meter.drain()
    legal_hits = 0
    start = time.perf_counter()
    for messages, legal in cases:
        if constrained:
            result = backend.chat(messages, choices=legal)
        else:
            result = backend.chat(messages, max_tokens=max_tokens)
        legal_hits += match_choice(result.text, legal) is not None
    elapsed = time.perf_counter() - start
    usage = backend.meter.drain()
    return {
        "decisions_per_s": len(cases) / elapsed,
        "prompt_tokens": usage["prompt_tokens"] / len(cases),
        "completion_tokens": usage["completion_tokens"] / len(cases),
        "legal_rate": legal_hits / len(cases),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--decisions", type=int, default=12)
    parser.add_argument("--max-tokens", type=int, default=16)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    start = time.perf_counter()
    backend = LocalBackend.embedded(threads=args.threads)
    print(f"embedded SmolLM2-135M-Instruct loaded in {time.perf_counter() - start:.2f} s")
    cases = prompts(args.decisions, args.seed)
    backend.chat(cases[0][0], max_tokens=2)  # warm-up, not timed
    free = run(backend, cases, constrained=False, max_tokens=args.max_tokens)
    choice = run(backend, cases, constrained=True, max_tokens=args.max_tokens)
    print(f"{args.decisions} decisions on cosplay/2048-v0, {args.threads} torch threads")
    print(f"{'mode':<22}{'decisions/s':>12}{'prompt tok/dec':>16}{'out tok/dec':>13}"
          f"{'legal reply':>13}")  # fmt: skip
    for name, row in (("free generation", free), ("constrained choice", choice)):
        print(f"{name:<22}{row['decisions_per_s']:>12.2f}{row['prompt_tokens']:>16.1f}"
              f"{row['completion_tokens']:>13.1f}{row['legal_rate']:>12.0%}")  # fmt: skip
    ratio = choice["decisions_per_s"] / free["decisions_per_s"]
    print(f"constrained / free: {ratio:.2f}x decisions per second")


if __name__ == "__main__":
    main()
