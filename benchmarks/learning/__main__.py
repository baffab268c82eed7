"""Does training make the model decide better? Base vs SFT vs SFT+GRPO on held-out 2048 states.

The primary measure of the issue "co-evolution that learns": one decision per state, on
held-out 2048 states sampled from seeded scripted (expectimax) and random play, each scored by
that step's own outcome as the teacher values it: the expectimax value of the chosen move,
normalised per state to [0, 1] over the legal moves (1: the teacher's move, 0: the worst legal
move), so every state weighs the same. The move's merge score is reported beside it; it is not
the primary score because it rewards grabbing merges now, which the teacher rightly does not.
Every condition sees the full decision-agent prompt (``SkillAgent``, no skill bank) and is
evaluated on the same states, decoding greedily (the agent's temperature 0, as it plays in
``cosplay bench``; training samples at the GRPO temperature), so differences are paired.

* base: the model with no adapter;
* SFT: cold-start SFT of the action adapter on the teacher's rendered replies for the training
  states (``TeacherAgent``: the reply the agent should have given, in its own format);
* SFT+GRPO: then GRPO on same-prompt groups of training states (the loop's
  ``state_groups``: G completions of one prompt, each rewarded by the same normalised teacher
  value; unusable replies get a format penalty);
* co-evolution: ``cosplay coevolve`` itself (the whole method, with the skill bank): cold-start
  SFT of all five adapters on scripted-teacher episodes, then iterations of rollouts, GRPO on
  the decision adapters with per-decision credit, and the bank agent's update with its own
  GRPO; its best checkpoint (by validation) is evaluated with its bank in the prompt.

Training and evaluation states come from disjoint seed ranges (no checkpoint is chosen, so
no validation set is needed). Prints, per condition: the mean score with a 95% CI, the score
of the moves its own replies chose, the mean merge score, the fallback rate (replies a rule
replaced), truncated prompts, agreement with the teacher's move, wall time, and the paired
differences with 95% CIs; reference rows give the scores of random, the first legal move (the
fallback rule), a board-imitation learner fitted to the training states and the teacher.

A second table (``--episode-seeds N``, off by default because it costs about an hour on a
CPU) plays whole 2048 episodes from N held-out seeds at ``--episode-horizon`` steps with each
condition and reports the game score. ``--conditions`` picks conditions; ``--reuse FILE``
takes conditions already measured by an earlier run of the same states (its ``--out`` JSON,
checked to have the same state settings; a condition trained with other settings is trained
again) instead of evaluating them again, so a condition added later is still paired with the
others.

Run from the repository root (the package imports itself as ``benchmarks.learning``):

    python -m benchmarks.learning                       # embedded SmolLM2-135M, CPU
    python -m benchmarks.learning --quick --model tiny  # seconds: keeps the pipeline working
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym

from benchmarks.learning.evaluate import (
    ADAPTERS,
    EVAL_SEEDS,
    TRAIN_SEEDS,
    BoardImitation,
    Condition,
    collect,
    evaluate,
    evaluate_episodes,
    reference_rows,
    teacher_moves,
    teacher_records,
)
from benchmarks.learning.report import CONDITIONS, EPISODE_SEEDS, report
from benchmarks.learning.train import run_coevolve, run_grpo, sft_examples
from cosplay_agents.core.atomic import write_text_atomic
from cosplay_agents.training.defaults import reply_budget
from cosplay_agents.training.optim.grpo_config import game_schedule
from cosplay_agents.training.optim.sft import SFTConfig, train_sft

#: Settings that define the states and how they are scored: a reused result must share them.
STATE_SETTINGS = ("model", "eval_states", "max_prompt_tokens", "seed")
_SFT = ("train_states", "sft_epochs", "decision_weight")
_GRPO = ("grpo_iterations", "grpo_states", "group_size", "grpo_epochs")
#: Settings that define how each condition was trained: a condition measured with others is
#: trained and measured again rather than reused.
TRAINING_SETTINGS = {
    "base": (),
    "sft": _SFT,
    "sft+grpo": _SFT + _GRPO,
    "coevolve": (
        "coevolve_iterations",
        "coevolve_episodes",
        "coevolve_sft_episodes",
        "coevolve_horizon",
        "sft_epochs",
        "decision_weight",
        "group_size",
        "grpo_states",
        "grpo_epochs",
    ),
}


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="python -m benchmarks.learning", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("--model", default="smollm2", help="smollm2 (embedded), tiny, or a folder")
    p.add_argument("--train-states", type=int, default=256)
    p.add_argument("--eval-states", type=int, default=200)
    p.add_argument("--sft-epochs", type=int, default=2)
    p.add_argument(
        "--decision-weight",
        type=float,
        default=10.0,
        help="SFT loss weight of the reply's ACTION tokens (1: a plain token mean)",
    )
    p.add_argument("--grpo-iterations", type=int, default=4)
    p.add_argument("--grpo-states", type=int, default=32, help="groups per GRPO iteration")
    p.add_argument("--group-size", type=int, default=4)
    p.add_argument("--grpo-epochs", type=int, help="passes per GRPO update (default: Table 4)")
    p.add_argument("--max-prompt-tokens", type=int, default=1536)
    p.add_argument("--conditions", default=",".join(CONDITIONS), help="comma-separated")
    p.add_argument("--reuse", type=Path, help="take measured conditions from this --out JSON")
    p.add_argument("--coevolve-iterations", type=int, default=2)
    p.add_argument("--coevolve-episodes", type=int, default=2, help="rollouts per iteration")
    p.add_argument("--coevolve-sft-episodes", type=int, default=4, help="teacher episodes")
    p.add_argument("--coevolve-horizon", type=int, default=50, help="steps per rollout")
    p.add_argument("--coevolve-dir", type=Path, help="run folder (default: beside --out)")
    p.add_argument("--episode-seeds", type=int, default=0, help="whole episodes (0: none)")
    p.add_argument("--episode-horizon", type=int, default=50)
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
        args.coevolve_iterations, args.coevolve_episodes = 1, 1
        args.coevolve_sft_episodes, args.coevolve_horizon = 1, 4
        args.episode_seeds, args.episode_horizon = min(args.episode_seeds, 2), 4
    args.conditions = [c.strip() for c in args.conditions.split(",") if c.strip()]
    unknown = sorted(set(args.conditions) - set(CONDITIONS))
    if unknown:
        p.error(f"unknown conditions {unknown}; choose from {', '.join(CONDITIONS)}")
    return args


def reused_results(args: argparse.Namespace) -> dict[str, Any]:
    """Conditions measured by an earlier run of the same states (``--reuse``).

    A condition trained with other settings (:data:`TRAINING_SETTINGS`) is left out, so that
    asking for it trains and measures it again instead of reporting the old one.
    """
    if args.reuse is None:
        return {}
    doc = json.loads(args.reuse.read_text())
    earlier = doc["args"]
    differ = [k for k in STATE_SETTINGS if earlier.get(k) != getattr(args, k)]
    if differ:
        sys.exit(f"--reuse {args.reuse}: measured with other state settings {differ}")
    if args.episode_seeds and earlier.get("episode_seeds") != args.episode_seeds:
        sys.exit(f"--reuse {args.reuse}: its episodes used other seeds; drop --episode-seeds")
    reused = {}
    for name, row in doc["results"].items():
        if name not in CONDITIONS:
            continue
        other = [k for k in TRAINING_SETTINGS[name] if earlier.get(k) != getattr(args, k)]
        if other:
            print(f"--reuse: not reusing {name}, trained with other settings {other}",
                  file=sys.stderr)  # fmt: skip
            continue
        reused[name] = row | {"reused": str(args.reuse.name)}
    return reused


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    import torch  # noqa: PLC0415  (optional `local` extra (torch), loaded on use)

    from cosplay_agents.training.optim.adapters import AdapterModel  # noqa: PLC0415
    from cosplay_agents.training.optim.grpo import GRPOTrainer  # noqa: PLC0415

    torch.set_num_threads(args.threads)
    wall = time.perf_counter()
    train = collect(TRAIN_SEEDS, args.train_states, 3, 120)
    held_out = collect(EVAL_SEEDS, args.eval_states, 3, 120)
    episode_seeds = [EPISODE_SEEDS + i for i in range(args.episode_seeds)]
    model = AdapterModel.from_pretrained(args.model, names=ADAPTERS.names())
    budget = reply_budget("2048", model.tokenizer, ADAPTERS)
    grpo = game_schedule("2048").grpo.with_overrides(
        group_size=args.group_size, max_new_tokens=budget.tokens, epochs=args.grpo_epochs
    )
    trainer = GRPOTrainer(model, grpo, seed=args.seed)
    env = gym.make("cosplay/2048-v0", max_episode_steps=10_000)
    env.reset(seed=0)
    taught_train, taught_eval = teacher_records(train), teacher_records(held_out)
    results: dict[str, Any] = reused_results(args)
    wanted = [c for c in args.conditions if c not in results]

    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)

    def save() -> None:
        """Write what is done so far, so a long run that is stopped keeps its finished stages."""
        if args.out:
            doc = {"args": vars(args) | {"out": str(args.out)}, "results": results}
            write_text_atomic(args.out, json.dumps(doc, indent=1, default=str))

    def measure(name: str, condition: Condition, extra: dict[str, Any]) -> None:
        row = evaluate(condition, held_out, budget.tokens, env, taught_eval, args.max_prompt_tokens)
        if episode_seeds:
            row["episodes"] = evaluate_episodes(
                condition,
                episode_seeds,
                args.episode_horizon,
                budget.tokens,
                args.max_prompt_tokens,
            )
        results[name] = row | extra
        save()

    if "base" in wanted:
        measure("base", Condition(trainer, use_adapters=False), {})
    if {"sft", "sft+grpo"} & set(wanted):
        started = time.perf_counter()
        sft_loss = train_sft(
            model,
            sft_examples(taught_train),
            SFTConfig(
                epochs=args.sft_epochs,
                seed=args.seed,
                max_length=args.max_prompt_tokens + budget.tokens,
                decision_weight=args.decision_weight,
            ),
        )
        extra = {
            "train_seconds": time.perf_counter() - started,
            "loss": sft_loss.get("action_taking", []),
        }
        if "sft" in wanted:
            measure("sft", Condition(trainer, use_adapters=True), extra)
    if "sft+grpo" in wanted:
        started = time.perf_counter()
        log = run_grpo(args, trainer, train, taught_train, env)
        extra = {"train_seconds": time.perf_counter() - started, "grpo": log}
        measure("sft+grpo", Condition(trainer, use_adapters=True), extra)
    if "coevolve" in wanted:
        started = time.perf_counter()
        condition, extra = run_coevolve(args)
        extra["train_seconds"] = time.perf_counter() - started
        measure("coevolve", condition, extra)
    imitation = BoardImitation.fit(train, teacher_moves(taught_train))
    reference_rows(held_out, taught_eval, env, results, imitation)
    report(args, results, len(train), budget.tokens, time.perf_counter() - wall)
    save()
    return 0


if __name__ == "__main__":
    sys.exit(main())
