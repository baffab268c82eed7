"""Does training make the model decide better? Base vs SFT vs SFT+GRPO on held-out 2048 states.

The primary measure of the issue "co-evolution that learns": one decision per state, on
held-out 2048 states sampled from seeded scripted (expectimax) and random play, each scored by
that step's own outcome as the teacher values it: the expectimax value of the chosen move,
normalised per state to [0, 1] over the legal moves (1: the teacher's move, 0: the worst legal
move), so every state weighs the same. The move's merge score is reported beside it; it is not
the primary score because it rewards grabbing merges now, which the teacher rightly does not.
Every condition sees the full decision-agent prompt (``SkillAgent``, no skill bank) and is
evaluated on the same states with the same sampling seeds, so differences are paired.

* base: the model with no adapter;
* SFT: cold-start SFT of the action adapter on the teacher's rendered replies for the training
  states (``TeacherAgent``: the reply the agent should have given, in its own format);
* SFT+GRPO: then GRPO on same-prompt groups of training states (the loop's
  ``state_groups``: G completions of one prompt, each rewarded by the same normalised teacher
  value; unusable replies get a format penalty).

Training and evaluation states come from disjoint seed ranges (no checkpoint is chosen, so
no validation set is needed). Prints, per condition: the mean score with a 95% CI, the mean
merge score, the fallback rate (replies a rule replaced), truncated prompts, agreement with
the teacher's move, wall time, and the paired differences with 95% CIs; reference rows give
the random policy's and the teacher's scores on the same states.

    python benchmarks/learning.py                       # embedded SmolLM2-135M, CPU
    python benchmarks/learning.py --quick --model tiny  # seconds: keeps the pipeline working
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import cosplay_envs  # noqa: F401  (registers the ids)
from cosplay_agents.baselines import make_baseline
from cosplay_agents.baselines.twenty48 import ExpectimaxPolicy
from cosplay_agents.core.adapters import AdapterMap
from cosplay_agents.core.records import DecisionRecord
from cosplay_agents.core.seeding import derive_seed
from cosplay_agents.core.trajectory import Step
from cosplay_agents.decision.agent import SkillAgent
from cosplay_agents.harness.stats import t_ci
from cosplay_agents.training.chat import TrainerChatBackend
from cosplay_agents.training.defaults import reply_budget
from cosplay_agents.training.groups import GroupConfig, RecordedEpisode, state_groups
from cosplay_agents.training.grpo_config import game_schedule
from cosplay_agents.training.rollout import TeacherAgent, TeacherBackend
from cosplay_agents.training.sft import SFTConfig, SFTExample, train_sft
from cosplay_envs.core import restore_env, snapshot_env

#: Only the action adapter is trained here; every other function would ask the base model.
ADAPTERS = AdapterMap.from_mapping(
    dict.fromkeys(("retrieval", "segmentation", "contract", "curator"))
)
TRAIN_SEEDS, EVAL_SEEDS = 0, 50_000  # disjoint seed ranges: episodes never cross


@dataclass(frozen=True)
class State:
    """One decision state: where it came from, the env state, what the agent sees, and the
    teacher's normalised value of each legal move."""

    key: str
    snapshot: Any
    observation: Any
    info: dict[str, Any]
    values: dict[int, float]


def normalised_values(observation: Any) -> dict[int, float]:
    """Expectimax value of each legal move, scaled to [0, 1] over the legal moves."""
    board = tuple(int(e) for e in np.asarray(observation["observation"]).reshape(-1))
    raw = ExpectimaxPolicy().move_values(board)
    low, high = min(raw.values()), max(raw.values())
    return {a: (v - low) / (high - low) if high > low else 1.0 for a, v in raw.items()}


def collect(first_seed: int, count: int, every: int, horizon: int) -> list[State]:
    """``count`` states, every ``every``-th decision of seeded expectimax and random episodes."""
    env = gym.make("cosplay/2048-v0", max_episode_steps=horizon)
    states: list[State] = []
    seed = first_seed
    while len(states) < count:
        policy = make_baseline("scripted" if seed % 2 == 0 else "random", "2048", seed)
        obs, info = env.reset(seed=seed)
        for t in range(horizon):
            if t % every == every - 1 and len(states) < count:
                values = normalised_values(obs)
                states.append(State(f"{seed}-{t}", snapshot_env(env), obs, info, values))
            obs, _, terminated, truncated, info = env.step(policy.act(obs, info))
            if terminated or truncated:
                break
        seed += 1
    env.close()
    return states


def merge_score(env: gym.Env, state: State, action: int) -> float:
    """The merge score of playing ``action`` in ``state``."""
    restore_env(env, state.snapshot)
    return float(env.step(action)[1])


def teacher_records(states: list[State]) -> list[DecisionRecord]:
    """The agent's prompt for each state, answered in its format by the expectimax teacher."""
    out = []
    for state in states:
        agent = SkillAgent(
            TeacherBackend(ADAPTERS),
            "2048",
            skills="none",
            use_adapters=True,
            adapters=ADAPTERS,
            history=0,
            name="teacher",
        )
        teacher = TeacherAgent(make_baseline("scripted", "2048", 0), agent)
        teacher.act(state.observation, state.info)
        out.append(agent.records[-1])
    return out


def evaluate(
    trainer: Any,
    states: list[State],
    adapters: bool,
    tokens: int,
    env: gym.Env,
    teacher: list[DecisionRecord],
    limit: int,
) -> dict[str, Any]:
    """One greedy-seeded decision per state: scores, fallbacks, truncations, agreement."""
    started = time.perf_counter()
    scores, merges, fallbacks, truncations, agree = [], [], 0, 0, 0
    backend = TrainerChatBackend(trainer, max_prompt_tokens=limit)
    for state, taught in zip(states, teacher, strict=True):
        agent = SkillAgent(
            backend,
            "2048",
            skills="none",
            use_adapters=adapters,
            adapters=ADAPTERS,
            max_tokens=tokens,
            history=0,
            seed=derive_seed("eval", state.key),
        )
        action = int(agent.act(state.observation, state.info))
        record = agent.records[-1]
        scores.append(state.values.get(action, 0.0))
        merges.append(merge_score(env, state, action))
        fallbacks += record.fallback
        truncations += bool(record.truncation.get("truncated"))
        agree += record.action_text == taught.action_text
        if len(scores) % 50 == 0:
            print(f"  evaluated {len(scores)}/{len(states)} states", file=sys.stderr)
    n = len(states)
    return {
        "scores": scores,
        "merges": merges,
        "fallback_rate": fallbacks / n,
        "truncations": truncations,
        "agreement": agree / n,
        "seconds": time.perf_counter() - started,
    }


def t_interval(values: list[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95% Student-t interval (the harness's own)."""
    summary = t_ci(values)
    return summary.mean, summary.half_width


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", default="smollm2", help="smollm2 (embedded), tiny, or a folder")
    p.add_argument("--train-states", type=int, default=256)
    p.add_argument("--eval-states", type=int, default=200)
    p.add_argument("--sft-epochs", type=int, default=2)
    p.add_argument("--grpo-iterations", type=int, default=4)
    p.add_argument("--grpo-states", type=int, default=32, help="groups per GRPO iteration")
    p.add_argument("--group-size", type=int, default=4)
    p.add_argument("--grpo-epochs", type=int, help="passes per GRPO update (default: Table 4)")
    p.add_argument("--max-prompt-tokens", type=int, default=1536)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--threads", type=int, default=1, help="torch threads (1: two threads spin on 2 cores)"
    )
    p.add_argument("--quick", action="store_true", help="a few states and steps (CI)")
    p.add_argument("--out", type=Path, help="also write the results as JSON here")
    args = p.parse_args(argv)
    if args.quick:
        args.train_states, args.eval_states, args.sft_epochs = 8, 6, 1
        args.grpo_iterations, args.grpo_states, args.group_size = 1, 2, 2

    import torch  # noqa: PLC0415  (optional `local` extra (torch), loaded on use)

    from cosplay_agents.training.adapters import AdapterModel  # noqa: PLC0415
    from cosplay_agents.training.grpo import GRPOTrainer  # noqa: PLC0415

    torch.set_num_threads(args.threads)
    wall = time.perf_counter()
    train = collect(TRAIN_SEEDS, args.train_states, 3, 120)
    held_out = collect(EVAL_SEEDS, args.eval_states, 3, 120)
    model = AdapterModel.from_pretrained(args.model, names=ADAPTERS.names())
    budget = reply_budget("2048", model.tokenizer, ADAPTERS)
    grpo = game_schedule("2048").grpo.with_overrides(
        group_size=args.group_size, max_new_tokens=budget.tokens, epochs=args.grpo_epochs
    )
    trainer = GRPOTrainer(model, grpo, seed=args.seed)
    env = gym.make("cosplay/2048-v0", max_episode_steps=10_000)
    env.reset(seed=0)
    taught_train, taught_eval = teacher_records(train), teacher_records(held_out)
    results: dict[str, Any] = {}

    def save() -> None:
        """Write what is done so far, so a long run that is stopped keeps its finished stages."""
        if args.out:
            doc = {"args": vars(args) | {"out": str(args.out)}, "results": results}
            args.out.write_text(json.dumps(doc, indent=1, default=float))

    results["base"] = evaluate(
        trainer, held_out, False, budget.tokens, env, taught_eval, args.max_prompt_tokens
    )
    save()
    started = time.perf_counter()
    examples = [
        SFTExample(
            "action_taking",
            r.prompt[-1]["content"],
            r.calls[-1].completion,
            messages=tuple((m["role"], m["content"]) for m in r.prompt),
        )
        for r in taught_train
    ]
    sft_cfg = SFTConfig(
        epochs=args.sft_epochs, seed=args.seed, max_length=args.max_prompt_tokens + budget.tokens
    )
    sft_loss = train_sft(model, examples, sft_cfg)
    sft_seconds = time.perf_counter() - started
    results["sft"] = evaluate(
        trainer, held_out, True, budget.tokens, env, taught_eval, args.max_prompt_tokens
    )
    results["sft"]["train_seconds"] = sft_seconds
    results["sft"]["loss"] = sft_loss.get("action_taking", [])
    save()
    started = time.perf_counter()
    episodes = [
        RecordedEpisode(
            i,
            [
                Step(
                    0,
                    "player",
                    "",
                    0,
                    "",
                    0.0,
                    dict(s.info.get("predicates", {})),
                    extras=r.as_dict(),
                )
            ],
            [s.snapshot],
        )
        for i, (s, r) in enumerate(zip(train, taught_train, strict=True))
    ]
    grpo_log = []
    for it in range(args.grpo_iterations):
        samples, report = state_groups(
            trainer,
            "action_taking",
            episodes,
            env,
            {},
            GroupConfig(states=args.grpo_states, lookahead=0),
            seed=derive_seed(args.seed, "grpo", it),
            outcome=lambda episode, t, action: train[episode.seed].values.get(int(action), 0.0),
        )
        step = trainer.step(samples).as_dict()
        grpo_log.append({**report.as_dict(), "kl": step["kl"], "loss": step["loss"]})
        print(f"grpo {it + 1}/{args.grpo_iterations}: {grpo_log[-1]}", file=sys.stderr)
    results["sft+grpo"] = evaluate(
        trainer, held_out, True, budget.tokens, env, taught_eval, args.max_prompt_tokens
    )
    results["sft+grpo"]["train_seconds"] = time.perf_counter() - started
    results["sft+grpo"]["grpo"] = grpo_log

    def random_move(state: State) -> int:
        legal = np.flatnonzero(state.observation["action_mask"])
        return int(np.random.default_rng(derive_seed("random", state.key)).choice(legal))

    references = {
        "random (reference)": [random_move(s) for s in held_out],
        "teacher (reference)": [
            int(r.option_actions[r.options.index(r.action_text)]) for r in taught_eval
        ],
    }
    print(
        f"\n2048, one decision per held-out state: {len(held_out)} states (seeds from "
        f"{EVAL_SEEDS}), trained on {len(train)} (seeds from {TRAIN_SEEDS}); model "
        f"{args.model}; reply budget {budget.tokens} tokens; "
        f"{time.perf_counter() - wall:.0f} s in all"
    )
    print(
        "\n| condition | teacher-valued score (95% CI) | merge score | fallback rate "
        "| truncated | agrees with teacher | eval s |"
    )
    print("|:---|:---:|:---:|:---:|:---:|:---:|:---:|")
    for name in ("base", "sft", "sft+grpo"):
        r = results[name]
        mean, half = t_interval(r["scores"])
        print(
            f"| {name} | {mean:.3f} ± {half:.3f} | {np.mean(r['merges']):.2f} | "
            f"{r['fallback_rate']:.1%} | {r['truncations']} | {r['agreement']:.1%} | "
            f"{r['seconds']:.0f} |"
        )
    for name, moves in references.items():
        scores = [s.values.get(a, 0.0) for s, a in zip(held_out, moves, strict=True)]
        merges = [merge_score(env, s, a) for s, a in zip(held_out, moves, strict=True)]
        mean, half = t_interval(scores)
        results[name] = {"scores": scores, "merges": merges}
        print(f"| {name} | {mean:.3f} ± {half:.3f} | {np.mean(merges):.2f} | - | - | - | - |")
    print("\n| paired difference | mean (95% CI) | CI above zero |")
    print("|:---|:---:|:---:|")
    for a, b in (("sft", "base"), ("sft+grpo", "sft"), ("sft+grpo", "base")):
        diff = [x - y for x, y in zip(results[a]["scores"], results[b]["scores"], strict=True)]
        mean, half = t_interval(diff)
        results[f"{a} - {b}"] = {"mean": mean, "half_width": half}
        print(f"| {a} - {b} | {mean:+.3f} ± {half:.3f} | {'yes' if mean - half > 0 else 'no'} |")
    save()
    return 0


if __name__ == "__main__":
    sys.exit(main())
