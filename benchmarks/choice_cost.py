"""What one Tetris decision costs the embedded model: today's agent prompt against option choice.

On real Tetris states (a few seeded games played by the baseline policies) with the embedded
SmolLM2-135M-Instruct, it times in one run:

(a) today's agent path: :class:`~cosplay_agents.decision.SkillAgent` with constrained choice
    (its full prompt, every legal placement scored by log-likelihood), a handful of decisions
    only since each takes seconds, from the start of seed 0's game; no skill bank, so only
    the action call is paid (the cheapest form of today's path);
(b) a compact option prompt (built here: the board, the piece, one line per distinct effect
    ``A: lines 0, new holes 0, height 5``, shuffled) read by ``LocalBackend.choose_option``
    in one forward pass over the recorded states in game order, for float32 and bfloat16
    weights, 1 and 2 torch threads, with and without the prefix cache.

It prints prompt tokens, cached tokens and decisions per second per row, the ratio of each
compact row to the agent path, and how often bfloat16 and the cache pick what float32 without
a cache picks. The compact prompt puts what stays the same first (instructions, then the
board, whose empty top rows repeat), so the prefix cache has something to reuse.

    python benchmarks/choice_cost.py [--decisions 8] [--agent-decisions 3] [--seeds 0,1]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from agent_episode import time_episode

import cosplay_envs  # noqa: F401  (registers the envs)
from cosplay_agents.baselines import make_baseline
from cosplay_agents.decision import SkillAgent
from cosplay_agents.llm import OPTION_LABELS, LocalBackend
from cosplay_envs.tetris import rules

ENV_ID = "cosplay/Tetris-v0"
SYSTEM = (
    "You play Tetris on a 10x20 board. Each turn you place the current piece. Good placements "
    "clear lines, make no new holes and keep the stack low. The user lists the distinct "
    "placements by letter with their effect. Answer with the letter of the best one only."
)
#: Policies that play the games the states come from, by seed (alternating).
POLICIES = ("scripted", "random")


@dataclass(frozen=True)
class State:
    """One decision point: the env's text and each legal placement's effect."""

    text: str
    effects: dict[str, dict[str, int]]


def effects_of(env: Any, info: dict[str, Any]) -> dict[str, dict[str, int]]:
    """``info["action_effects"]``, or the same numbers from the env's placement previews."""
    if "action_effects" in info:
        return info["action_effects"]
    game = env.unwrapped._game
    previews = rules.preview_placements(game.board, game.heights, game.current)
    return {
        rules.ACTION_NAMES[a]: {
            "lines": int(previews.lines[a]),
            "new_holes": int(previews.new_holes[a]),
            "height": int(previews.height_after[a]),
        }
        for a in np.flatnonzero(previews.mask)
    }


def collect_states(seeds: list[int], per_seed: int, skip: int) -> list[State]:
    """``per_seed`` consecutive states of each seed's game, after ``skip`` warm-up moves."""
    states = []
    for k, seed in enumerate(seeds):
        policy = make_baseline(POLICIES[k % len(POLICIES)], "tetris", seed=seed)
        env = gym.make(ENV_ID)
        obs, info = env.reset(seed=seed)
        step = 0
        while len(states) < (k + 1) * per_seed:
            if step >= skip:
                states.append(State(obs["text"], effects_of(env, info)))
            obs, _, terminated, truncated, info = env.step(policy.act(obs, info))
            step += 1
            if terminated or truncated:
                obs, info = env.reset(seed=seed + 1000 + step)
        env.close()
    return states


def compact_messages(state: State, rng: np.random.Generator) -> tuple[list[dict[str, str]], int]:
    """The option prompt of ``state`` and its option count.

    Placements with the same effect are one option (the model could not tell them apart);
    the options are shuffled so no position means anything. The board and piece lines come
    from the env's text, the score header (which changes every move) left out.
    """
    lines = state.text.splitlines()
    board = lines[1 : lines.index(next(x for x in lines if x.startswith("Rotations of")))]
    stack = next(x for x in lines if x.startswith("Stack height"))
    distinct = sorted({(e["lines"], e["new_holes"], e["height"]) for e in state.effects.values()})
    order = rng.permutation(len(distinct))
    options = [
        f"{OPTION_LABELS[i]}: lines {distinct[j][0]}, new holes {distinct[j][1]}, "
        f"height {distinct[j][2]}"
        for i, j in enumerate(order)
    ]
    user = "\n".join([*board, stack, "Placements:", *options, "Which letter?"])
    return [{"role": "system", "content": SYSTEM}, {"role": "user", "content": user}], len(order)


def time_compact(
    backend: LocalBackend, cases: list[tuple[list[dict[str, str]], int]], threads: int, prefix: bool
) -> dict[str, Any]:
    """Time ``choose_option`` over ``cases`` in order (a game's decisions follow one another)."""
    torch.set_num_threads(threads)
    backend.prefix_slots = 2 if prefix else 0
    backend.choose_option(*cases[0])  # warm-up, not timed
    backend.clear_prefix_cache()
    picks, logprobs, prompt, cached = [], [], 0, 0
    start = time.perf_counter()
    for messages, n in cases:
        choice = backend.choose_option(messages, n)
        picks.append(choice.index)
        logprobs.append(choice.logprobs)
        prompt += choice.prompt_tokens
        cached += choice.cached_tokens
    elapsed = time.perf_counter() - start
    return {
        "per_s": len(cases) / elapsed,
        "prompt": prompt / len(cases),
        "cached": cached / len(cases),
        "picks": picks,
        "logprobs": logprobs,
    }


def time_agent(backend: LocalBackend, decisions: int, threads: int) -> dict[str, Any]:
    """Today's path: the SkillAgent playing ``decisions`` moves with log-likelihood choice."""
    torch.set_num_threads(threads)
    agent = SkillAgent(backend, "tetris", seed=0, constrained=True)
    episode = time_episode(agent, ENV_ID, decisions)
    return {
        "per_s": episode.per_second,
        "prompt": episode.per_decision("prompt_tokens"),
        "cached": 0.0,
        "n": episode.decisions,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--decisions", type=int, default=8, help="compact decisions per row")
    parser.add_argument("--agent-decisions", type=int, default=3, help="agent-path decisions")
    parser.add_argument("--seeds", default="0,1", help="comma-separated game seeds")
    parser.add_argument("--skip", type=int, default=8, help="moves played before recording")
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    per_seed = -(-args.decisions // len(seeds))
    states = collect_states(seeds, per_seed, args.skip)[: args.decisions]
    rng = np.random.default_rng(0)
    cases = [compact_messages(s, rng) for s in states]
    start = time.perf_counter()
    backends = {dtype: LocalBackend.embedded(dtype=dtype) for dtype in ("float32", "bfloat16")}
    print(f"embedded SmolLM2-135M-Instruct loaded twice in {time.perf_counter() - start:.1f} s; "
          f"{len(cases)} Tetris states from seeds {seeds} "
          f"({', '.join(POLICIES[: len(seeds)])} play)")  # fmt: skip
    rows: list[tuple[str, str, int, str, dict[str, Any]]] = []
    agent = time_agent(backends["float32"], args.agent_decisions, threads=2)
    rows.append((f"agent ({agent['n']} dec)", "float32", 2, "-", agent))
    for dtype, backend in backends.items():
        for threads in (1, 2):
            for prefix in (False, True):
                row = time_compact(backend, cases, threads, prefix)
                rows.append(("compact", dtype, threads, "yes" if prefix else "no", row))
    print(f"{'path':<16}{'dtype':<10}{'threads':>7}{'prefix':>8}{'prompt tok':>12}"
          f"{'cached tok':>12}{'dec/s':>9}{'x agent':>9}")  # fmt: skip
    for path, dtype, threads, prefix, row in rows:
        ratio = row["per_s"] / agent["per_s"]
        print(f"{path:<16}{dtype:<10}{threads:>7}{prefix:>8}{row['prompt']:>12.0f}"
              f"{row['cached']:>12.0f}{row['per_s']:>9.2f}{ratio:>8.1f}x")  # fmt: skip
    compact = [r for r in rows if r[0] == "compact"]
    reference = compact[0][4]  # float32, 1 thread, no cache
    for _, dtype, threads, prefix, row in compact[1:]:
        same = np.mean([a == b for a, b in zip(row["picks"], reference["picks"], strict=True)])
        drift = max(
            float(np.max(np.abs(np.subtract(a, b))))
            for a, b in zip(row["logprobs"], reference["logprobs"], strict=True)
        )
        print(f"{dtype} {threads} thread(s) prefix {prefix}: same pick as float32 "
              f"{same:.0%}, max |logprob diff| {drift:.4f}")  # fmt: skip
    ratio = reference["prompt"] / agent["prompt"]
    print(f"compact / agent prompt tokens: {ratio:.2f}")
    for backend in backends.values():
        backend.close()


if __name__ == "__main__":
    main()
