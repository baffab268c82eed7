"""Whole episodes, trained against base: does constrained-choice SFT make the model play better?

``python -m benchmarks.learning.episodes --game tetris`` (from the repository root):

1. the reference rows on the evaluation seeds: random, the first legal move, the scripted
   teacher, the best fixed rule that reads only the printed effects (Tetris: fewest new holes,
   then most lines, then lowest stack; 2048: most merges, then most points, then most empty
   cells) and a non-LLM learner fitted to the same labels (softmax regression on each option's
   printed effects: what the labels alone are worth from what the prompt shows);
2. the base embedded model choosing among the options (the decision agent, ``decide="option"``);
3. SFT of the ``action`` adapter on teacher-labelled states
   (:mod:`cosplay_agents.training.option_recipe`), then the same episodes with it.

The evaluation seeds are fixed here, before any training, and disjoint from the training
seeds (the recipe's ``train_seeds``). Every row is mean +- 95 % t-interval over seeds with n;
trained - base is paired by seed. Each LLM row shows its fallbacks (an option choice cannot
fall back; they are counted anyway) and where its picks fell in the shown list (shuffled per
decision, so a model that learned a position gains nothing). ``--out`` saves everything as
JSON; ``--reuse`` skips what a previous run saved with the same settings.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from cosplay_agents.baselines import make_baseline
from cosplay_agents.core.policy import legal_action_ids
from cosplay_agents.core.seeding import parse_seeds
from cosplay_agents.decision.options import build_options
from cosplay_agents.harness.report.stats import t_ci
from cosplay_agents.llm.embedded import ensure_embedded_model
from cosplay_agents.llm.local_backend import LocalBackend
from cosplay_agents.training.optim.adapters import LoraSettings
from cosplay_agents.training.optim.choice import ChoiceConfig
from cosplay_agents.training.option_recipe import (
    OPTION_ADAPTER,
    OptionRecipe,
    label_states,
    play_option_agent,
    train_option_adapter,
)
from cosplay_agents.training.rollout.teacher_values import LabelledState
from cosplay_envs.catalog import resolve_game

#: Held-out evaluation seeds, chosen before any training (the recipe trains from 300000 up).
EVAL_SEEDS = "900000-900031"

#: The printed-effects rule of each game: the key it sorts the options by (smallest first).
EFFECT_RULES: dict[str, Callable[[Mapping[str, int]], tuple[int, ...]]] = {
    "tetris": lambda e: (e["new_holes"], -e["lines"], e["height"]),
    "2048": lambda e: (-e["merges"], -e["score"], -e["empty"]),
}


class FirstLegal:
    """The first legal action: the agent's own fallback rule, and a floor any learner must beat."""

    name = "first legal move"

    def reset(self, seed: int | None = None) -> None:
        """Nothing to forget."""

    def act(self, observation: Mapping[str, Any], info: Mapping[str, Any]) -> int:
        """The lowest legal id."""
        return int(legal_action_ids(observation)[0])


class EffectRule:
    """Picks by the printed effects alone, with a fixed key (ties: the first in list order)."""

    def __init__(self, key: Callable[[Mapping[str, int]], Any], name: str) -> None:
        self.key, self.name = key, name

    def reset(self, seed: int | None = None) -> None:
        """Nothing to forget."""

    def act(self, observation: Mapping[str, Any], info: Mapping[str, Any]) -> int:
        """The legal action whose effect has the smallest key."""
        ids = [int(i) for i in legal_action_ids(observation)]
        effects = info["action_effects"]
        names = list(info["valid_actions"])
        best = min(range(len(ids)), key=lambda k: self.key(effects[names[k]]))
        return ids[best]


def _effect_features(effects: Sequence[Mapping[str, int]]) -> np.ndarray:
    """Each option's effect as a vector, plus a constant (the learner's inputs)."""
    return np.array([[*map(float, e.values()), 1.0] for e in effects])


class EffectLearner(EffectRule):
    """Softmax regression on the options' printed effects, fitted to the soft teacher targets."""

    def __init__(self, weights: np.ndarray) -> None:
        super().__init__(lambda e: -float(_effect_features([e])[0] @ weights), "effect learner")

    @classmethod
    def fit(
        cls, states: Sequence[LabelledState], temperature: float, steps: int = 400
    ) -> EffectLearner:
        """Gradient descent on the cross-entropy to ``softmax(value / T)`` over merged options."""
        data = []
        for state in states:
            options = build_options(
                state.valid_actions, list(state.action_ids), state.action_effects, rng=None
            )
            value = dict(zip(state.valid_actions, state.values, strict=True))
            v = np.array([value[n] for n in options.names]) / temperature
            target = np.exp(v - v.max())
            data.append((_effect_features(options.effects), target / target.sum()))
        weights = np.zeros(data[0][0].shape[1])
        scale = np.abs(np.concatenate([x for x, _ in data])).max(axis=0) + 1e-9
        for _ in range(steps):
            grad = np.zeros_like(weights)
            for x, target in data:
                z = (x / scale) @ weights
                p = np.exp(z - z.max())
                grad += (x / scale).T @ (p / p.sum() - target)
            weights -= 0.5 * grad / len(data)
        return cls(weights / scale)


def play_policy(game: str, policy: Any, seeds: Sequence[int], max_steps: int) -> list[float]:
    """One episode per seed; each episode's return."""
    env = gym.make(resolve_game(game).env_id, max_episode_steps=max_steps)
    returns = []
    try:
        for seed in seeds:
            policy.reset(seed=seed)
            observation, info = env.reset(seed=seed)
            total, done = 0.0, False
            while not done:
                observation, reward, terminated, truncated, info = env.step(
                    policy.act(observation, info)
                )
                total += float(reward)
                done = terminated or truncated
            returns.append(total)
    finally:
        env.close()
    return returns


def _row(name: str, returns: Sequence[float], **extra: Any) -> dict[str, Any]:
    summary = t_ci(returns)
    return {
        "name": name,
        "returns": list(returns),
        "mean": summary.mean,
        "ci": summary.half_width,
        **extra,
    }


def _llm_row(name: str, rows: Sequence[Mapping[str, Any]], seconds: float) -> dict[str, Any]:
    shown = [(p, n) for r in rows for p, n in zip(r["picks"], r["options"], strict=True)]
    picks = [p / (n - 1) for p, n in shown if n > 1]
    decisions = sum(r["decisions"] for r in rows)
    return _row(
        name,
        [r["return"] for r in rows],
        decisions=decisions,
        fallbacks=sum(r["fallbacks"] for r in rows),
        decisions_per_s=decisions / seconds if seconds else 0.0,
        # Where the picks fell in the shown (shuffled) list: 0 first, 1 last.
        pick_position_mean=float(np.mean(picks)) if picks else float("nan"),
        pick_first_share=float(np.mean([p == 0 for r in rows for p in r["picks"]])),
    )


def _backend(adapter_dir: Path | None, dtype: str, threads: int) -> LocalBackend:
    adapters = {OPTION_ADAPTER: adapter_dir / OPTION_ADAPTER} if adapter_dir else None
    return LocalBackend(ensure_embedded_model(), adapters=adapters, dtype=dtype, threads=threads)


def main(argv: Sequence[str] | None = None) -> None:
    """Run the conditions, print the table, save the results."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.learning.episodes", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--game", default="tetris", choices=sorted(EFFECT_RULES))
    parser.add_argument("--eval-seeds", default=EVAL_SEEDS)
    parser.add_argument("--max-steps", type=int, default=100, help="the evaluation horizon")
    parser.add_argument("--train-seeds", default="300000-300011", help="behaviour episodes")
    parser.add_argument("--train-steps", type=int, default=100, help="actions per training episode")
    parser.add_argument("--temperature", type=float, default=2.0, help="soft-target T")
    parser.add_argument("--epochs", type=int, default=1)
    parser.add_argument("--lr", type=float, default=2e-4)
    parser.add_argument("--top-layers", type=int, default=10, help="LoRA in the last N layers")
    parser.add_argument("--dtype", default="bfloat16")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("runs/learning-episodes"))
    parser.add_argument("--skip-base", action="store_true", help="leave out the base-model row")
    args = parser.parse_args(argv)
    game = resolve_game(args.game).key
    seeds = parse_seeds(args.eval_seeds)
    recipe = OptionRecipe(
        game=game,
        train_seeds=tuple(parse_seeds(args.train_seeds)),
        max_steps=args.train_steps,
        target_temperature=args.temperature,
        sft=ChoiceConfig(epochs=args.epochs, batch_size=8, lr=args.lr),
        lora=LoraSettings(top_layers=args.top_layers),
        dtype=args.dtype,
    )
    args.out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    for name in ("random", "scripted"):
        rows.append(
            _row(name, play_policy(game, make_baseline(name, game, seed=0), seeds, args.max_steps))
        )
    rows.append(_row("first legal move", play_policy(game, FirstLegal(), seeds, args.max_steps)))
    rule = EffectRule(EFFECT_RULES[game], "printed-effects rule")
    rows.append(_row(rule.name, play_policy(game, rule, seeds, args.max_steps)))
    started = time.perf_counter()
    states = label_states(recipe)
    label_s = time.perf_counter() - started
    learner = EffectLearner.fit(states, recipe.target_temperature)
    rows.append(_row(learner.name, play_policy(game, learner, seeds, args.max_steps)))
    _print(rows, seeds, args)
    if not args.skip_base:
        started = time.perf_counter()
        base = play_option_agent(
            _backend(None, args.dtype, args.threads), game, seeds, args.max_steps
        )
        rows.append(_llm_row("base (smollm2, options)", base, time.perf_counter() - started))
        _print(rows, seeds, args)
    started = time.perf_counter()
    trained = train_option_adapter(recipe, args.out / "sft", states)
    train_s = time.perf_counter() - started
    started = time.perf_counter()
    sft = play_option_agent(
        _backend(args.out / "sft" / "adapters", args.dtype, args.threads),
        game, seeds, args.max_steps, trained=True,
    )  # fmt: skip
    rows.append(_llm_row("SFT (smollm2 + LoRA, options)", sft, time.perf_counter() - started))
    result = {
        "game": game,
        "eval_seeds": args.eval_seeds,
        "max_steps": args.max_steps,
        "recipe": trained,
        "label_seconds": label_s,
        "train_seconds": train_s,
        "sft_seconds_per_example": train_s / max(1, trained["examples"]),
        "rows": rows,
    }
    (args.out / "results.json").write_text(json.dumps(result, indent=1))
    _print(rows, seeds, args)
    print(
        f"labels: {len(states)} states in {label_s:.0f} s; SFT {trained['examples']} examples "
        f"in {train_s:.0f} s ({result['sft_seconds_per_example']:.2f} s/example), prompt "
        f"{trained['prompt_tokens_mean']:.0f} tokens, {trained['options_mean']:.1f} options"
    )


def _print(rows: Sequence[Mapping[str, Any]], seeds: Sequence[int], args: Any) -> None:
    by_name = {r["name"]: r for r in rows}
    print(f"\n{args.game}, {len(seeds)} held-out seeds ({args.eval_seeds}), {args.max_steps} steps")
    print("| condition | return (mean +- 95% CI) | n | fallbacks | picks: mean position, first |")
    print("|---|---|---|---|---|")
    for r in rows:
        llm = "decisions" in r
        fall = f"{r['fallbacks']}/{r['decisions']}" if llm else "-"
        pos = f"{r['pick_position_mean']:.2f}, {r['pick_first_share']:.0%}" if llm else "-"
        cell = f"{r['mean']:.1f} +- {r['ci']:.1f}"
        print(f"| {r['name']} | {cell} | {len(r['returns'])} | {fall} | {pos} |")
    base, sft = by_name.get("base (smollm2, options)"), by_name.get("SFT (smollm2 + LoRA, options)")
    if base and sft:
        diff = t_ci(np.subtract(sft["returns"], base["returns"]))
        print(f"SFT - base, paired by seed: {diff.mean:+.1f} +- {diff.half_width:.1f} "
              f"(ratio {sft['mean'] / max(base['mean'], 1e-9):.1f}x)")  # fmt: skip


if __name__ == "__main__":
    main()
