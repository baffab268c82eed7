"""The learning benchmark's printed tables (``__main__`` measures what they show).

Kept apart so that what is printed, and how each cell is computed from the saved results
(the same JSON ``--out`` writes), reads on its own.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from benchmarks.learning.evaluate import EVAL_SEEDS, TRAIN_SEEDS, t_interval

CONDITIONS = ("base", "sft", "sft+grpo", "coevolve")
EPISODE_SEEDS = 60_000  # whole-episode seeds: disjoint from the state seeds and coevolve's

PAIRS = (
    ("sft", "base"),
    ("sft+grpo", "sft"),
    ("sft+grpo", "base"),
    ("coevolve", "sft+grpo"),
    ("coevolve", "base"),
)


REFERENCES = (
    "random (reference)",
    "first legal move (reference)",
    "board imitation (reference)",
    "teacher (reference)",
)


def own_replies(row: dict[str, Any]) -> str:
    """Mean score of the states where the condition's own reply chose the move (no fallback).

    The full score mixes in the fallback rule's moves; this is the model's part alone (not
    paired: each condition falls back on other states).
    """
    if "fallbacks" not in row:  # measured before the benchmark kept them
        return "-"
    own = [s for s, fell in zip(row["scores"], row["fallbacks"], strict=True) if not fell]
    return f"{np.mean(own):.3f} (n={len(own)})" if own else "- (n=0)"


def skill_fallbacks(row: dict[str, Any]) -> str:
    """Skill choices a rule made because the model's reply did not name a skill, of all."""
    if "skill_selections" not in row:  # measured before the benchmark counted them
        return "-"
    if not row["skill_selections"]:
        return "none asked"
    return f"{row['skill_fallbacks']} of {row['skill_selections']}"


def report(
    args: argparse.Namespace, results: dict[str, Any], trained_on: int, tokens: int, wall: float
) -> None:
    """The primary table, the paired differences and (if played) the whole-episode table."""
    done = [c for c in CONDITIONS if c in results]
    print(
        f"\n2048, one decision per held-out state: {args.eval_states} states (seeds from "
        f"{EVAL_SEEDS}), trained on {trained_on} (seeds from {TRAIN_SEEDS}); model "
        f"{args.model}; reply budget {tokens} tokens; {wall:.0f} s in all"
    )
    print(
        "\n| condition | teacher-valued score (95% CI) | its own replies' score | merge score "
        "| fallback rate | skill-choice fallbacks | truncated | agrees with teacher | eval s "
        "| measured |"
    )
    print("|:---|:---:|:---:|:---:|:---:|:---:|:---:|:---:|:---:|:---|")
    for name in done:
        r = results[name]
        mean, half = t_interval(r["scores"])
        print(
            f"| {name} | {mean:.3f} ± {half:.3f} | {own_replies(r)} | "
            f"{np.mean(r['merges']):.2f} | {r['fallback_rate']:.1%} | {skill_fallbacks(r)} | "
            f"{r['truncations']} | "
            f"{r['agreement']:.1%} | {r['seconds']:.0f} | {r.get('reused', 'this run')} |"
        )
    for name in REFERENCES:
        if name in results:
            mean, half = t_interval(results[name]["scores"])
            print(
                f"| {name} | {mean:.3f} ± {half:.3f} | - | "
                f"{np.mean(results[name]['merges']):.2f} | - | - | - | - | this run |"
            )
    print("\n| paired difference | mean (95% CI) | CI above zero |")
    print("|:---|:---:|:---:|")
    for a, b in PAIRS:
        if a in results and b in results:
            diff = [x - y for x, y in zip(results[a]["scores"], results[b]["scores"], strict=True)]
            mean, half = t_interval(diff)
            results[f"{a} - {b}"] = {"mean": mean, "half_width": half}
            print(
                f"| {a} - {b} | {mean:+.3f} ± {half:.3f} | {'yes' if mean - half > 0 else 'no'} |"
            )
    played = [c for c in done if "episodes" in results[c]]
    if not played:
        return
    print(
        f"\nWhole episodes: {args.episode_seeds} held-out seeds (from {EPISODE_SEEDS}), "
        f"{args.episode_horizon} steps each (the env's cap is 200: a reduced CPU horizon)"
    )
    print(
        "\n| condition | game score (95% CI) | fallback rate | skill-choice fallbacks "
        "| truncated | decisions | s |"
    )
    print("|:---|:---:|:---:|:---:|:---:|:---:|:---:|")
    for name in played:
        e = results[name]["episodes"]
        mean, half = t_interval(e["returns"])
        print(
            f"| {name} | {mean:.1f} ± {half:.1f} | {e['fallback_rate']:.1%} | "
            f"{skill_fallbacks(e)} | {e['truncations']} | {e['decisions']} | {e['seconds']:.0f} |"
        )
